"""State signatures of the worlds, importable without starting (or importing) a simulator."""

from __future__ import annotations

import functools
from collections.abc import Mapping

from skillbank.spec import StateSignature

#: The thesis' grid regions; on an integer grid each is one cell: r (2, 2), g (5, 5), b (2, 7).
GRID_REGIONS: Mapping[str, str] = {
    "r": "(1 < x < 3) & (1 < y < 3)",
    "g": "(4 < x < 6) & (4 < y < 6)",
    "b": "(1 < x < 3) & (6 < y < 8)",
}

#: The plates worlds' "sight" box: ``hand_in_sight`` holds when ``p_h`` is strictly inside.
SIGHT_LOW: tuple[float, float, float] = (0.35, -0.25, 0.25)
SIGHT_HIGH: tuple[float, float, float] = (0.65, 0.25, 0.50)
#: The thesis' reach threshold of 5 cm.
REACH = 0.05
PLATES_DIM = 22
PLATES_FIELDS: Mapping[str, tuple[int, int]] = {
    "q": (0, 7),
    "p_r": (7, 10),
    "p_g": (10, 13),
    "p_b": (13, 16),
    "p_h": (16, 19),
    "p_ee": (19, 22),
}


def grid_signature(regions: Mapping[str, str] = GRID_REGIONS) -> StateSignature:
    """Fields ``x`` (index 0) and ``y`` (index 1); one actionable predicate per region."""
    return _grid_signature(tuple(regions.items()))


# A signature is immutable and parsing its predicates costs about a millisecond each: every
# world made (a composition's exact model, a validation's env) would parse them again.
@functools.lru_cache(maxsize=64)
def _grid_signature(regions: tuple[tuple[str, str], ...]) -> StateSignature:
    return StateSignature.build(
        dim=2, fields={"x": 0, "y": 1}, predicates={k: (v, True) for k, v in regions}
    )


@functools.lru_cache(maxsize=64)
def plates_signature(reach: float = REACH) -> StateSignature:
    """The 22-value plates signature.

    ``psi_i = norm(p_i - p_ee) < reach`` for ``i in r, g, b, h`` (actionable; robustness
    ``reach - ||p_i - p_ee||``) and ``hand_in_sight``, box membership of ``p_h``
    (non-actionable: the user decides it).
    """
    lo, hi = SIGHT_LOW, SIGHT_HIGH
    in_sight = " & ".join(f"{lo[i]} < p_h[{i}] < {hi[i]}" for i in range(3))
    predicates: dict[str, tuple[str, bool]] = {
        f"psi_{k}": (f"norm(p_{k} - p_ee) < {reach}", True) for k in ("r", "g", "b", "h")
    }
    predicates["hand_in_sight"] = (in_sight, False)
    return StateSignature.build(dim=PLATES_DIM, fields=PLATES_FIELDS, predicates=predicates)
