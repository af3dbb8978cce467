"""skillbank.registry."""
