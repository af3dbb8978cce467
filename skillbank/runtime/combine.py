"""How component values combine into a composed value (THEORY.md sec. 4).

``max`` (the seed's method), ``average`` (Haarnoja et al. 2018) and ``soft``
(``alpha log sum exp(Q_i / alpha)``), each over the components still relevant; 0 where none is.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from skillbank.errors import ConfigError

METHODS: tuple[str, ...] = ("max", "average", "soft")


def combine_values(
    values: NDArray[np.float64], mask: NDArray[np.bool_], method: str, alpha: float = 1.0
) -> NDArray[np.float64]:
    """Combine ``values (k, ...)`` over the components where ``mask (k, ...)`` holds."""
    any_relevant = mask.any(axis=0)
    if method == "max":
        out = np.where(mask, values, -np.inf).max(axis=0)
    elif method == "average":
        out = np.where(mask, values, 0.0).sum(axis=0) / np.maximum(mask.sum(axis=0), 1)
    elif method == "soft":
        scaled = np.where(mask, values / alpha, -np.inf)
        top = scaled.max(axis=0)
        safe_top = np.where(np.isfinite(top), top, 0.0)
        total = np.where(mask, np.exp(scaled - safe_top), 0.0).sum(axis=0)
        out = alpha * (safe_top + np.log(np.where(total > 0, total, 1.0)))
    else:
        raise ConfigError(f"unknown composition method {method!r} (use one of {METHODS})")
    return np.where(any_relevant, out, 0.0).astype(np.float64)
