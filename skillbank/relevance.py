"""Which undecided components can still change whether a product accepts (plain Python).

A component of a product automaton is *relevant* in a product state when some outcome of
the other undecided components makes the acceptance formula's value depend on it; only
relevant components take part in the composed critic there (theory sec. 4). The automata
(:mod:`skillbank.acceptance`) and the downloaded runtime
(:mod:`skillbank.runtime.automaton`) both decide it with :func:`relevant_components`, so the
library and a downloaded policy always agree, on one bound.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence

#: Undecided components up to which relevance is decided exactly (2 ** (k - 1) evaluations
#: per component); beyond it every undecided component counts as relevant, an
#: over-approximation that keeps composing rather than refusing.
MAX_EXACT_RELEVANCE = 14


def relevant_components(
    undecided: Sequence[int], accepts: Callable[[int], bool]
) -> tuple[int, ...]:
    """The components of ``undecided`` whose outcome can change ``accepts``.

    ``accepts(mask)`` is the acceptance formula's value when the undecided components whose
    bits are set in ``mask`` are accepted and the other undecided ones are not (the decided
    components at their outcomes, which the caller fixes).
    """
    if len(undecided) > MAX_EXACT_RELEVANCE:
        return tuple(undecided)
    out = []
    for i in undecided:
        others = [j for j in undecided if j != i]
        for bits in itertools.product((0, 1), repeat=len(others)):
            mask = 0
            for j, bit in zip(others, bits, strict=True):
                mask |= bit << j
            if accepts(mask) != accepts(mask | (1 << i)):
                out.append(i)
                break
    return tuple(out)
