"""The composition rules against their per-entry definitions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skillbank.errors import ConfigError
from skillbank.runtime.combine import combine_values


def _naive(values: np.ndarray, relevant: np.ndarray, method: str, alpha: float) -> np.ndarray:
    k, n = relevant.shape
    out = np.zeros(values.shape[1:])
    for j in range(n):
        chosen = [values[i, j] for i in range(k) if relevant[i, j]]
        if not chosen:
            continue
        stack = np.stack(chosen)
        if method == "max":
            out[j] = stack.max(axis=0)
        elif method == "average":
            out[j] = stack.mean(axis=0)
        else:
            out[j] = alpha * np.log(np.exp(stack / alpha).sum(axis=0))
    return out


@settings(max_examples=80, deadline=None)
@given(
    k=st.integers(1, 5),
    n=st.integers(1, 12),
    actions=st.sampled_from([None, 1, 4]),
    method=st.sampled_from(["max", "average", "soft"]),
    alpha=st.sampled_from([0.05, 1.0, 3.0]),
    seed=st.integers(0, 1000),
)
def test_combination_matches_its_definition(
    k: int, n: int, actions: int | None, method: str, alpha: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    shape = (k, n) if actions is None else (k, n, actions)
    values = rng.normal(scale=2.0, size=shape)
    relevant = rng.random((k, n)) < 0.6
    got = combine_values(values, relevant, method, alpha)
    np.testing.assert_allclose(got, _naive(values, relevant, method, alpha), rtol=1e-9, atol=1e-9)


def test_soft_tends_to_max_as_alpha_shrinks() -> None:
    values = np.array([[1.0, -2.0], [0.5, 3.0]])
    relevant = np.ones((2, 2), dtype=bool)
    soft = combine_values(values, relevant, "soft", 1e-3)
    np.testing.assert_allclose(soft, values.max(axis=0), atol=1e-2)
    upper = values.max(axis=0) + 1e-3 * math.log(2)
    assert np.all(soft <= upper + 1e-12)


def test_unknown_method_is_refused() -> None:
    with pytest.raises(ConfigError):
        combine_values(np.zeros((1, 1)), np.ones((1, 1), dtype=bool), "min")
