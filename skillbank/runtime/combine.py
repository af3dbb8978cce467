"""How component values combine into a composed value (theory sec. 4).

``max`` (the thesis' method), ``average`` (Haarnoja et al. 2018) and ``soft``
(``alpha log sum exp(Q_i / alpha)``), each over the components still relevant; 0 where none is.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from skillbank.methods import check_method


def combine_values(
    values: NDArray[np.float64], relevant: NDArray[np.bool_], method: str, alpha: float = 1.0
) -> NDArray[np.float64]:
    """Combine ``values (k, n, ...)`` over the components where ``relevant (k, n)`` holds.

    Irrelevant entries are excluded by adding ``-inf`` (max, soft) or a zero weight (average),
    one pass over the values each.
    """
    check_method(method)
    shape = relevant.shape + (1,) * (values.ndim - 2)
    none = ~relevant.any(axis=0)
    if method == "average":
        weights = relevant.reshape(shape)
        count = np.maximum(relevant.sum(axis=0), 1).reshape(shape[1:])
        out = (values * weights).sum(axis=0) / count
    else:
        penalty = np.where(relevant, 0.0, -np.inf).reshape(shape)
        if method == "max":
            out = (values + penalty).max(axis=0)
        else:
            scaled = values / alpha + penalty
            top = scaled.max(axis=0)
            safe = np.where(np.isfinite(top), top, 0.0)
            with np.errstate(divide="ignore"):
                out = alpha * (safe + np.log(np.exp(scaled - safe).sum(axis=0)))
    out = np.asarray(out, dtype=np.float64)
    out[none] = 0.0
    return out
