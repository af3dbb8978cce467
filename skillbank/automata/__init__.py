"""skillbank.automata: TLTL -> FSPA translation, product automata, JSON and DOT forms."""

from skillbank.automata.fspa import FSPA, Edge, to_fspa
from skillbank.automata.guards import Guard

__all__ = ["FSPA", "Edge", "Guard", "to_fspa"]
