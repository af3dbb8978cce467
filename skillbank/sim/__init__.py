"""skillbank.sim."""
