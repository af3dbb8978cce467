"""skillbank.workers."""
