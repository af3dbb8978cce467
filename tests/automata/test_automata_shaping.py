"""The shaping potential: progress hops of FSPAs and products, and Phi's values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skillbank.acceptance import Acceptance
from skillbank.automata import FSPA, to_fspa
from skillbank.automata.product import product
from skillbank.automata.shaping import Potential, ShapingPotential, progress_hops
from skillbank.errors import ConfigError
from skillbank.spec import StateSignature, parse

GRID = StateSignature.build(
    2,
    {"x": 0, "y": 1},
    {"r": "x > 5", "g": "y > 5", "b": "x < 1", "seen": ("y < -5", False)},
)


def fspa(text: str) -> FSPA:
    return to_fspa(parse(text, GRID), GRID)


def _hops_by_path(f: FSPA, states: list[list[float]]) -> list[float]:
    hops = progress_hops(f)
    out, q = [], f.initial
    for s in states:
        q = f.step(q, np.asarray(s, dtype=np.float64))
        out.append(float(hops[q]))
    return out


def test_sequence_needs_one_literal_per_remaining_visit() -> None:
    """Traverse-shaped: 3, 2, 1, 0 along r, g, b, though one valuation could jump to the end."""
    f = fspa("F(r & F(g & F b))")
    here = [[0.5, 0.0], [6.0, 0.0], [3.0, 6.0], [0.5, 6.0]]  # nothing, r, g, b
    assert _hops_by_path(f, here) == [3.0, 2.0, 1.0, 0.0]
    assert float(progress_hops(f)[f.initial]) == 3.0


def test_the_trap_is_unreachable_and_accepting_states_are_zero() -> None:
    f = fspa("!r U g")
    hops = progress_hops(f)
    assert f.trap is not None and math.isinf(hops[f.trap])
    assert all(hops[q] == 0.0 for q in f.accepting)
    assert hops[f.initial] == 1.0


def test_an_edge_the_environment_takes_costs_nothing() -> None:
    """``seen`` is non-actionable: a path through it is free of literals the agent must make."""
    f = fspa("F seen | F(r & g)")
    assert float(progress_hops(f)[f.initial]) == 0.0
    g = fspa("F(r & g)")
    assert float(progress_hops(g)[g.initial]) == 2.0


def test_product_hops_sum_under_and_and_take_the_min_under_or() -> None:
    a, b = fspa("F r & F g"), fspa("F b")
    ha, hb = progress_hops(a), progress_hops(b)
    for acceptance, combine in ((Acceptance.all(2), sum), (Acceptance.any(2), min)):
        p = product([a, b], acceptance)
        hp = progress_hops(p)
        for q in range(p.n_states):
            qa, qb = p.component_states(q)
            assert hp[q] == combine([ha[qa], hb[qb]])


def test_lazy_product_measures_states_as_they_are_met() -> None:
    a, b = fspa("F r & F g"), fspa("F b")
    p = product([a, b], Acceptance.all(2), lazy=True)
    phi = ShapingPotential(p, Potential())
    q = p.step(p.initial, np.array([6.0, 0.0]))  # r seen: one literal fewer
    assert phi.from_robustness(q, 0.0) == -2.0  # at rho = 0 only the hop part is left
    assert phi.from_robustness(p.initial, 0.0) == -3.0


def test_potential_values_follow_the_definition() -> None:
    f = fspa("F(r & F(g & F b))")
    w = Potential(hop_weight=2.0, distance_weight=0.5, clip=3.0)
    phi = ShapingPotential(f, w)
    hops = progress_hops(f)
    rng = np.random.default_rng(0)
    states = rng.uniform(-10, 10, size=(200, 2))
    qs = rng.integers(0, f.n_states, size=200)
    rho = f.d_robustness(qs, states)
    expected = -2.0 * hops[qs] + 0.5 * np.clip(np.where(np.isfinite(rho), rho, -3.0), -3.0, 0.0)
    terminal = np.array([f.is_terminal(int(q)) for q in qs])
    expected[terminal] = 0.0
    np.testing.assert_allclose(phi(qs, states), expected)
    for q, s in zip(qs[:20].tolist(), states[:20], strict=True):
        single = phi.from_robustness(q, float(f.d_robustness(np.array([q]), s[None, :])[0]))
        assert single == pytest.approx(float(phi(np.array([q]), s[None, :])[0]))


@pytest.mark.parametrize("field", ["hop_weight", "distance_weight", "clip"])
@pytest.mark.parametrize("value", [-1.0, math.inf, math.nan])
def test_bad_weights_are_refused(field: str, value: float) -> None:
    with pytest.raises(ConfigError, match=field):
        Potential(**{field: value})
