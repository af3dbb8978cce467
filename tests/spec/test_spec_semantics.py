"""The thesis' formulas on small trajectories with hand-computed robustness; edge cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skillbank.errors import ShapeError, SpecError, UnknownPredicateError
from skillbank.spec import (
    StateSignature,
    parse,
    robustness,
    robustness_naive,
    satisfies,
    smooth_robustness,
)

GRID = StateSignature.build(
    2,
    {"x": 0, "y": 1},
    {
        "r": "(1 < x < 3) & (1 < y < 3)",
        "g": "(4 < x < 6) & (4 < y < 6)",
        "b": "(1 < x < 3) & (6 < y < 8)",
    },
)
ROBOT = StateSignature.build(
    22,
    {"q": (0, 7), "p_r": (7, 10), "p_g": (10, 13), "p_b": (13, 16), "p_h": (16, 19)}
    | {"p_ee": (19, 22)},
    {
        "psi_r": "norm(p_r - p_ee) < 0.05",
        "psi_g": "norm(p_g - p_ee) < 0.05",
        "psi_b": "norm(p_b - p_ee) < 0.05",
        "psi_h": "norm(p_h - p_ee) < 0.05",
        "hand_in_sight": ("0.3 < p_h[0] < 0.7 & 0.1 < p_h[1] < 0.5", False),
    },
)
TRAVERSE = "F(psi_r & F(psi_g & F psi_b))"
INTERRUPT = "(hand_in_sight -> F psi_h) U psi_b"


def check(text: str, sig: StateSignature, traj: np.ndarray, expected: float) -> None:
    formula = parse(text, sig)
    value = robustness(formula, sig, traj)
    assert value.shape == ()
    assert float(value) == pytest.approx(expected, abs=1e-12)
    assert float(robustness_naive(formula, sig, traj)) == pytest.approx(expected, abs=1e-12)
    if expected != 0:
        assert bool(satisfies(formula, sig, traj)) == (expected > 0)


# Grid: r at (2, 2), g at (5, 5), b at (2, 7). A region's robustness is the distance to its
# nearest bound, e.g. r at (0, 0) is min(0 - 1, 3 - 0, 0 - 1, 3 - 0) = -1. On the trajectory
# (0, 0), (2, 2), (5, 5): r = (-1, 1, -2), g = (-4, -2, 1), b = (-6, -4, -2).
VISITS_R_THEN_G = np.array([[0, 0], [2, 2], [5, 5]], dtype=float)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("r", -1.0),
        ("F r", 1.0),
        ("F g", 1.0),
        ("F r & F g", 1.0),
        ("F b", -2.0),
        ("G !b", 2.0),  # !b = (6, 4, 2)
        ("X r", 1.0),
        ("X X X r", -math.inf),  # strong next: false past the end
        # phi T psi: max over pairs t'' < t' of min(phi(t''), psi(t')).
        ("r T g", 1.0),  # pairs (0,1): -2, (0,2): -1, (1,2): 1
        ("g T r", -2.0),  # pairs (0,1): -4, (0,2): -4, (1,2): -2
        # !r = (1, -1, 2); t' = 0: g(0) = -4; t' = 1: min(-2, 1); t' = 2: min(1, 1, -1) = -1.
        ("!r U g", -1.0),
        ("G(r -> X g)", 1.0),  # max(-r, X g) = (max(1, -2), max(-1, 1), max(2, -inf))
    ],
)
def test_grid_formulas(text: str, expected: float) -> None:
    check(text, GRID, VISITS_R_THEN_G, expected)


def test_grid_order_does_not_matter_for_the_conjunction() -> None:
    back = VISITS_R_THEN_G[::-1].copy()  # r = (-2, 1, -1), g = (1, -2, -4)
    check("F r & F g", GRID, back, 1.0)
    check("r T g", GRID, back, -2.0)  # pairs (0,1): -2, (0,2): -4, (1,2): -4


def robot_states(
    ee: list[tuple[float, float, float]], hand: tuple[float, float, float]
) -> np.ndarray:
    """Plates on a line: red at (0,0,0), green at (1,0,0), blue at (2,0,0)."""
    states = np.zeros((len(ee), 22))
    states[:, 7:10] = (0, 0, 0)
    states[:, 10:13] = (1, 0, 0)
    states[:, 13:16] = (2, 0, 0)
    states[:, 16:19] = hand
    states[:, 19:22] = ee
    return states


FAR_HAND = (5.0, 5.0, 0.0)  # hand_in_sight = min(4.7, -4.3, 4.9, -4.5) = -4.5
IN_SIGHT = (0.5, 0.3, 0.0)  # hand_in_sight = min(0.2, 0.2, 0.2, 0.2) = 0.2


def test_traverse_in_order() -> None:
    # psi_r = (0.04, -0.97, -1.95), psi_g = (-0.94, 0.03, -0.95), psi_b = (-1.94, -0.93, 0.05)
    # F psi_b = 0.05 everywhere; F(psi_g & .) = 0.03 at 0; psi_r & . = 0.03 at 0.
    traj = robot_states([(0.01, 0, 0), (1.02, 0, 0), (2.0, 0, 0)], FAR_HAND)
    check(TRAVERSE, ROBOT, traj, 0.03)


def test_traverse_in_reverse_order_fails() -> None:
    # ee at b, g, r: F psi_b = (0.05, -0.93, -1.94); psi_g & F psi_b = (-0.95, -0.93, -1.94);
    # F of it = (-0.93, -0.93, -1.94); psi_r & . = (-1.95, -0.97, -1.94); F = -0.97.
    traj = robot_states([(2.0, 0, 0), (1.02, 0, 0), (0.01, 0, 0)], FAR_HAND)
    check(TRAVERSE, ROBOT, traj, -0.97)


def test_interrupt_with_the_hand_out_of_sight() -> None:
    # hand_in_sight -> F psi_h = max(4.5, F psi_h) = 4.5; U reaches psi_b(2) = 0.05.
    traj = robot_states([(0.01, 0, 0), (1.02, 0, 0), (2.0, 0, 0)], FAR_HAND)
    check(INTERRUPT, ROBOT, traj, 0.05)


def test_interrupt_with_the_hand_in_sight_but_never_reached() -> None:
    # F psi_h <= 0.05 - sqrt(0.49^2 + 0.3^2) < -0.2, so the left side is -0.2 at every step;
    # U = max(psi_b(0), min(-0.2, max(psi_b(1), min(-0.2, psi_b(2))))) = -0.2.
    traj = robot_states([(0.01, 0, 0), (1.02, 0, 0), (2.0, 0, 0)], IN_SIGHT)
    check(INTERRUPT, ROBOT, traj, -0.2)


def test_interrupt_with_the_hand_reached_before_blue() -> None:
    # ee at the hand, then at blue: F psi_h(0) = 0.05, psi_b(1) = 0.05, psi_b(0) < 0.
    traj = robot_states([(0.5, 0.3, 0.0), (2.0, 0, 0)], IN_SIGHT)
    check(INTERRUPT, ROBOT, traj, 0.05)
    # traverse: psi_r(0) = psi_g(0) = 0.05 - sqrt(0.34) bounds every choice of red.
    check(f"{TRAVERSE} & {INTERRUPT}", ROBOT, traj, 0.05 - math.sqrt(0.34))


def test_batches_and_shapes() -> None:
    formula = parse("F r & F g", GRID)
    batch = np.stack([VISITS_R_THEN_G, np.zeros((3, 2)), VISITS_R_THEN_G[::-1]])
    assert robustness(formula, GRID, batch).tolist() == [1.0, -4.0, 1.0]  # (0,0): min(-1, -4)
    assert satisfies(formula, GRID, batch).tolist() == [True, False, True]
    assert smooth_robustness(formula, GRID, batch, 10.0).shape == (3,)
    assert robustness(formula, GRID, batch[None]).shape == (1, 3)


def test_constants_are_infinite_and_stay_so_when_smoothed() -> None:
    traj = VISITS_R_THEN_G
    assert float(robustness(parse("true"), GRID, traj)) == math.inf
    assert float(robustness(parse("false"), GRID, traj)) == -math.inf
    assert float(smooth_robustness(parse("G true"), GRID, traj, 3.0)) == math.inf
    assert float(smooth_robustness(parse("F false"), GRID, traj, 3.0)) == -math.inf
    # r & true is exactly r; X at the last step is -inf and drops out of a smooth max.
    assert float(smooth_robustness(parse("r & true"), GRID, traj, 3.0)) == -1.0
    last = traj[-1:]
    assert float(smooth_robustness(parse("X r | g"), GRID, last, 3.0)) == 1.0
    assert float(smooth_robustness(parse("!X r"), GRID, last, 3.0)) == math.inf
    assert not satisfies(parse("X true"), GRID, last)


def test_single_step_trajectory() -> None:
    one = np.array([[2.0, 2.0]])
    check("F r", GRID, one, 1.0)
    check("G r", GRID, one, 1.0)
    check("r U g", GRID, one, -2.0)  # g at (2, 2) is min(-2, 4, -2, 4)
    check("r T r", GRID, one, -math.inf)  # no strictly later position


@pytest.mark.parametrize(
    "bad", [np.zeros((3, 3)), np.zeros(2), np.zeros((0, 2)), np.zeros((2, 0, 2)), "text"]
)
def test_trajectory_shape_errors(bad: object) -> None:
    formula = parse("F r", GRID)
    for semantics in (robustness, satisfies, robustness_naive):
        with pytest.raises(ShapeError):
            semantics(formula, GRID, bad)


@pytest.mark.parametrize("beta", [0.0, -1.0, math.inf, math.nan, True])
def test_bad_beta(beta: float) -> None:
    with pytest.raises(SpecError, match="beta"):
        smooth_robustness(parse("F r"), GRID, VISITS_R_THEN_G, beta)


def test_unknown_predicate_in_semantics() -> None:
    with pytest.raises(UnknownPredicateError):
        robustness(parse("F q"), GRID, VISITS_R_THEN_G)


def test_text_is_parsed_against_the_signature() -> None:
    assert float(robustness("F r & F g", GRID, VISITS_R_THEN_G)) == 1.0
    assert bool(satisfies("F r", GRID, VISITS_R_THEN_G))
    assert float(robustness_naive("F b", GRID, VISITS_R_THEN_G)) == -2.0
    with pytest.raises(UnknownPredicateError, match="did you mean 'r'"):
        robustness("F rr", GRID, VISITS_R_THEN_G)


def test_large_batches_are_evaluated_in_blocks_with_the_same_values(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import skillbank.spec.semantics as semantics

    traj = np.random.default_rng(1).integers(0, 8, size=(37, 20, 2)).astype(float)
    formula = parse("(F r & F g) U b | G !b", GRID)
    whole = robustness(formula, GRID, traj), satisfies(formula, GRID, traj)
    monkeypatch.setattr(semantics, "BLOCK", 50)  # blocks of 2 trajectories, the last one short
    blocked = robustness(formula, GRID, traj), satisfies(formula, GRID, traj)
    assert blocked[0].shape == (37,)
    np.testing.assert_array_equal(blocked[0], whole[0])
    np.testing.assert_array_equal(blocked[1], whole[1])
    np.testing.assert_array_equal(blocked[0], robustness_naive(formula, GRID, traj))
