"""skillbank.compose."""
