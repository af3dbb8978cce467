"""FSPA translation, stepping, D(q) and rewards."""

from __future__ import annotations

import random

import numpy as np
import pytest
from automata_reference import abcd_signature, random_formula
from hypothesis import given, settings
from hypothesis import strategies as st

from skillbank.automata import FSPA, to_fspa
from skillbank.automata.guards import full_table
from skillbank.automata.protocol import Automaton
from skillbank.errors import AutomatonError, ShapeError, UnknownPredicateError
from skillbank.spec import StateSignature, parse, satisfies

SIG = abcd_signature()
ROBOT = StateSignature.build(
    3,
    {"x": 0, "y": 1, "z": 2},
    {
        "psi_r": "x > 1",
        "psi_g": "y > 1",
        "psi_b": "z > 1",
        "psi_h": "x < -1",
        "hand_in_sight": ("y < -1", False),
        "r": "x > 1",
        "g": "y > 1",
        "b": "z > 1",
    },
)


def fspa(text: str, sig: StateSignature = ROBOT) -> FSPA:
    return to_fspa(parse(text, sig), sig)


@pytest.mark.parametrize(
    ("text", "n_states", "n_final", "has_trap"),
    [
        ("F r & F g", 4, 1, False),
        ("F b", 2, 1, False),
        ("F(psi_r & F(psi_g & F psi_b))", 4, 1, False),
        ("(hand_in_sight -> F psi_h) U psi_b", 4, 1, False),
        ("G !psi_r & F psi_g", 3, 0, True),  # accepting, never final
        ("G psi_r", 2, 0, True),
    ],
)
def test_seed_specs_give_the_expected_automata(
    text: str, n_states: int, n_final: int, has_trap: bool
) -> None:
    a = fspa(text)
    assert a.n_states == n_states
    assert len(a.final) == n_final
    assert (a.trap is not None) == has_trap
    assert a.initial == 0
    assert a.final <= a.accepting


def test_f_r_and_f_g_structure() -> None:
    a = fspa("F r & F g")
    assert a.atoms == ("g", "r")
    # From the start, seeing either region is progress: D(0) = g | r.
    assert set(a.D(0)) == {((0, True),), ((1, True),)}
    (final,) = a.final
    assert a.D(final) == ()
    assert a.non_terminal_states() == tuple(q for q in range(4) if q != final)


def test_guards_partition_valuations_and_self_loop_is_the_negation() -> None:
    rng = random.Random(7)
    for _ in range(60):
        f = random_formula(rng, 3, ("a", "b", "c"))
        a = to_fspa(f, SIG)
        full = full_table(len(a.atoms))
        for q in range(a.n_states):
            out = [e for e in a.edges if e.src == q]
            covered = 0
            for e in out:
                assert covered & e.guard.table == 0, "guards overlap"
                covered |= e.guard.table
            assert covered == full, "guards do not cover every valuation"
            loops = [e for e in out if e.dst == q]
            others = 0
            for e in out:
                if e.dst != q:
                    others |= e.guard.table
            assert (loops[0].guard.table if loops else 0) == full & ~others


def test_equivalent_formulas_give_identical_documents() -> None:
    one = fspa("F r & F g").to_json()
    two = fspa("F g & F r").to_json()
    one.pop("spec")
    two.pop("spec")
    assert one == two


formulas = st.builds(
    lambda seed, depth: random_formula(random.Random(seed), depth),
    st.integers(0, 10**9),
    st.integers(1, 4),
)
trajectories = st.integers(1, 7).flatmap(
    lambda t: st.lists(
        st.lists(st.sampled_from([-1.0, 1.0]), min_size=4, max_size=4), min_size=t, max_size=t
    )
)


@settings(max_examples=250, deadline=None)
@given(formulas, st.lists(trajectories, min_size=1, max_size=4))
def test_accepts_agrees_with_satisfies(formula: object, trajs: list[list[list[float]]]) -> None:
    a = to_fspa(formula, SIG)  # type: ignore[arg-type]
    for traj in trajs:
        arr = np.array(traj)
        assert a.accepts(arr) == bool(satisfies(formula, SIG, arr)), str(formula)  # type: ignore[arg-type]


@settings(max_examples=60, deadline=None)
@given(formulas, st.integers(0, 2**32 - 1))
def test_batched_stepping_agrees_with_single_steps(formula: object, seed: int) -> None:
    a = to_fspa(formula, SIG)  # type: ignore[arg-type]
    rng = np.random.default_rng(seed)
    trajs = rng.choice([-1.0, 1.0], size=(5, 6, 4))
    batch = a.accepts(trajs)
    assert isinstance(batch, np.ndarray)
    assert batch.tolist() == [a.accepts(t) for t in trajs]
    qs = rng.integers(0, a.n_states, size=20)
    states = rng.normal(size=(20, 4))
    assert a.step_batch(qs, states).tolist() == [
        a.step(int(q), s) for q, s in zip(qs, states, strict=True)
    ]


def test_d_robustness_and_rewards_by_hand() -> None:
    a = fspa("F r & F g")  # atoms (g, r): g iff y > 1, r iff x > 1
    states = np.array([[3.0, 0.0, 0.0], [0.0, 1.5, 0.0], [0.0, 0.0, 0.0]])
    qs = np.zeros(3, dtype=np.int64)
    # rho(D(0)) = max(rho(g), rho(r)) = max(y - 1, x - 1)
    np.testing.assert_allclose(a.d_robustness(qs, states), [2.0, 0.5, -1.0])
    np.testing.assert_allclose(a.reward(qs, states), [1.0, 1.0, 0.0])
    np.testing.assert_allclose(
        a.reward(qs, states, mode="dense", step_penalty=0.1), [1.9, 0.4, -1.1]
    )
    (final,) = a.final
    fq = np.full(3, final)
    assert np.all(np.isneginf(a.d_robustness(fq, states)))
    np.testing.assert_allclose(a.reward(fq, states, step_penalty=0.5), [-0.5] * 3)
    np.testing.assert_allclose(a.reward(fq, states, mode="dense"), [0.0] * 3)
    with pytest.raises(AutomatonError, match="reward mode"):
        a.reward(qs, states, mode="sparse")


def test_non_actionable_literals_gate_the_reward() -> None:
    a = fspa("(hand_in_sight -> F psi_h) U psi_b")
    hand = a.atoms.index("hand_in_sight")
    assert any(lit[0] == hand for clause in a.D(0) for lit in clause)
    # D(0) = psi_b | (hand_in_sight & !psi_h): out of sight only psi_b counts (z - 1 = -1);
    # in sight the second clause counts with its actionable part, -rho(psi_h) = 1 + x = 1.
    out_of_sight, in_sight = [0.0, 0.0, 0.0], [0.0, -5.0, 0.0]
    np.testing.assert_array_equal(a.d_robustness([0, 0], [out_of_sight, in_sight]), [-1.0, 1.0])
    np.testing.assert_array_equal(a.reward([0, 0], [out_of_sight, in_sight]), [0.0, 1.0])
    # A clause of non-actionable literals only is dropped: D = hand gives no clause at all.
    b = fspa("F hand_in_sight")
    assert b.D(0) == (((0, True),),)
    assert np.isneginf(b.d_robustness([0], [[0.0, -5.0, 0.0]]))[0]
    assert b.d_robustness([0], [[0.0, -5.0, 0.0]], actionable_only=False)[0] == 4.0


def test_encoding_and_protocol() -> None:
    a = fspa("F r & F g")
    enc = a.encode(np.array([0, 3, 1]))
    assert enc.shape == (3, a.encoding_dim) == (3, 4)
    assert enc.dtype == np.float32
    assert enc.argmax(axis=1).tolist() == [0, 3, 1]
    assert enc.sum() == 3
    assert isinstance(a, Automaton)


def test_bad_input_is_refused_clearly() -> None:
    a = fspa("F r & F g")
    with pytest.raises(AutomatonError, match="no automaton state"):
        a.step(7, np.zeros(3))
    with pytest.raises(AutomatonError, match="must lie in"):
        a.step_batch(np.array([0, 9]), np.zeros((2, 3)))
    with pytest.raises(ShapeError):
        a.step_batch(np.array([0, 1]), np.zeros((2, 5)))
    with pytest.raises(UnknownPredicateError, match="did you mean"):
        fspa("F psi_rr")
    many = " & ".join(f"F x > {i}" for i in range(17))
    with pytest.raises(AutomatonError, match="at most 16"):
        fspa(many)
