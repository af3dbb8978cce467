"""skillbank.api."""
