"""skillbank.automata."""
