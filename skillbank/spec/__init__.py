"""skillbank.spec."""
