"""The fast single-state transition equals the automaton's general API, for every world and spec.

``FSPATransition`` (plain floats, one atom evaluation) is what the wrapper steps with;
``ProtocolTransition`` goes through the automaton's batched public methods. They must agree
exactly (next state, ``rho(s', D(q))`` and reward) from every automaton state, on random
states, states on a coarse grid (ties, exact zeros) and states with extreme values.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from skillbank.automata import to_fspa
from skillbank.sim import world_signature
from skillbank.sim.transition import FSPATransition, ProtocolTransition
from skillbank.spec import parse

TRAVERSE = "F(psi_r & F(psi_g & F psi_b))"
INTERRUPT = "(hand_in_sight -> F psi_h) U psi_b"
CASES = [
    ("skillbank/GridWorld-v0", "F r & F g"),
    ("skillbank/GridWorld-v0", "F(r & F(g & F b)) & G !(x < 0)"),
    ("skillbank/GridWorld-v0", "(r -> F g) U b"),
    *[
        (world, spec)
        for world in ("skillbank/Plates-v0", "skillbank/PlatesEE-v0")
        for spec in (TRAVERSE, INTERRUPT, "F psi_g", "G !psi_g", "F (psi_h & X psi_r)")
    ],
]


def _states(dim: int, rng: np.random.Generator) -> np.ndarray:
    states = rng.normal(scale=0.6, size=(300, dim))
    states[:80] = np.round(states[:80] * 4) / 4
    states[80:90] = 0.0
    states[90:95] = rng.choice([math.inf, -math.inf, 1e300, -1e300, 0.0], size=(5, dim))
    return states


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


@pytest.mark.parametrize(("world_id", "spec"), CASES)
@pytest.mark.parametrize("mode", ["indicator", "dense"])
def test_fast_transition_equals_the_general_one(world_id: str, spec: str, mode: str) -> None:
    sig = world_signature(world_id)
    fspa = to_fspa(parse(spec, sig), sig)
    fast = FSPATransition(fspa, mode, 0.05)  # type: ignore[arg-type]
    general = ProtocolTransition(fspa, mode, 0.05)  # type: ignore[arg-type]
    checked = 0
    for state in _states(int(sig.dim), np.random.default_rng(hash(spec) % 2**32)):
        for q in range(fspa.n_states):
            # the wrapper passes the world's float32 observation as it comes
            with np.errstate(over="ignore"):  # 1e300 is inf in float32
                single = state.astype(np.float32)
            for got, want in (
                (fast(q, state), general(q, state)),
                (fast(q, single), general(q, single.astype(np.float64))),
            ):
                assert got[0] == want[0], (q, state.tolist())
                assert _same(got[1], want[1]), (q, got, want)
                assert _same(got[2], want[2]), (q, got, want)
            checked += 1
    assert checked >= 300 * 2
