"""Rewards gate each clause of D(q) by its non-actionable literals (the interrupt case)."""

from __future__ import annotations

import numpy as np

from skillbank.automata import to_fspa
from skillbank.automata.product import product
from skillbank.spec import StateSignature, parse

# x: distance-like coordinate of the agent; h: the environment's "hand" coordinate.
SIG = StateSignature.build(
    dim=3,
    fields={"x": 0, "y": 1, "h": 2},
    predicates={
        "goal": ("x > 1", True),
        "at_hand": ("y > 1", True),
        "hand": ("h > 0", False),
    },
)
INTERRUPT = "(hand -> F at_hand) U goal"


def _rewards(states: list[list[float]]) -> np.ndarray:
    fspa = to_fspa(parse(INTERRUPT, SIG), SIG)
    s = np.array(states, dtype=np.float64)
    return fspa.reward(np.zeros(len(s), dtype=np.int64), s)


def test_a_clause_whose_environment_literal_is_false_gives_no_reward() -> None:
    # hand out of sight, agent neither at the goal nor at the hand: nothing was achieved.
    assert _rewards([[0.0, 0.0, -1.0]])[0] == 0.0


def test_a_clause_in_force_rewards_its_actionable_part() -> None:
    # goal reached: rewarded whatever the hand does.
    np.testing.assert_array_equal(_rewards([[2.0, 0.0, -1.0], [2.0, 0.0, 1.0]]), [1.0, 1.0])


def test_without_an_actionable_literal_a_clause_is_dropped() -> None:
    fspa = to_fspa(parse("F hand", SIG), SIG)
    s = np.array([[0.0, 0.0, 1.0]])
    assert fspa.d_robustness(np.zeros(1, dtype=np.int64), s)[0] == -np.inf
    assert fspa.reward(np.zeros(1, dtype=np.int64), s)[0] == 0.0


def test_products_gate_the_same_way() -> None:
    a = to_fspa(parse(INTERRUPT, SIG), SIG)
    b = to_fspa(parse("F goal", SIG), SIG)
    prod = product([a, b], "0 & 1")
    rng = np.random.default_rng(0)
    states = rng.normal(scale=2.0, size=(200, 3))
    q0 = prod.step_batch(np.zeros(200, dtype=np.int64), states)
    nxt = rng.normal(scale=2.0, size=(200, 3))
    got = prod.d_robustness(q0, nxt)
    for k, q in enumerate(q0.tolist()):
        comp = prod.component_states(q)
        want = max(
            (
                prod.components[i].d_robustness([comp[i]], nxt[k : k + 1])[0]
                for i in prod.relevant(q)
            ),
            default=-np.inf,
        )
        assert got[k] == want
