"""skillbank.automata: TLTL -> FSPA translation, product automata, JSON and DOT forms.

* :func:`to_fspa`: the minimal deterministic, complete FSPA of a formula over a signature.
* :func:`product` / :class:`ProductFSPA`: products under a positive :class:`Acceptance`.
* :class:`Automaton`: the protocol both satisfy (stepping, flags, ``D``, rewards, encoding).
"""

from skillbank.acceptance import Acceptance
from skillbank.automata.fspa import FSPA, Edge, to_fspa
from skillbank.automata.guards import Guard
from skillbank.automata.product import ProductFSPA, product
from skillbank.automata.protocol import Automaton
from skillbank.automata.translate import MAX_ATOMS

__all__ = [
    "FSPA",
    "MAX_ATOMS",
    "Acceptance",
    "Automaton",
    "Edge",
    "Guard",
    "ProductFSPA",
    "product",
    "to_fspa",
]
