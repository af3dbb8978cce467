"""skillbank.skills."""
