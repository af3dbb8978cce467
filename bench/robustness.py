"""Robustness of the robot's traverse formula: O(T) recurrences against the nested definition.

    .venv/bin/python bench/robustness.py [--batch 1024] [--steps 1000] [--subset 128]

Random 22-dimensional states (7 joints, plates p_r p_g p_b, hand p_h, end effector p_ee).
The recurrences run on the whole batch. The naive O(T^2) definition is measured on the first
``--subset`` trajectories only (it is linear in the batch size, so its full-batch time is
estimated by scaling); the recurrences are also timed on that same subset, so one ratio compares
both on identical data and the other is the scaled estimate. Both must give equal values.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from skillbank.spec import (
    StateSignature,
    atoms,
    compile_atoms,
    parse,
    robustness,
    robustness_naive,
    satisfies,
    smooth_robustness,
)
from skillbank.spec.reference import naive_values
from skillbank.spec.semantics import ROBUST, evaluate, prepare

TRAVERSE = "F(psi_r & F(psi_g & F psi_b))"
ROBOT = StateSignature.build(
    22,
    {"q": (0, 7), "p_r": (7, 10), "p_g": (10, 13), "p_b": (13, 16), "p_h": (16, 19)}
    | {"p_ee": (19, 22)},
    {f"psi_{c}": f"norm(p_{c} - p_ee) < 0.05" for c in "rgbh"}
    | {"hand_in_sight": ("0.3 < p_h[0] < 0.7 & 0.1 < p_h[1] < 0.5", False)},
)


def best_time(fn: Callable[[], object], repeat: int) -> float:
    """The fastest of ``repeat`` runs, in seconds (the least disturbed by other load)."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def full_batch(traj: np.ndarray, repeat: int) -> float:
    """Time the three semantics on the whole batch; returns the robustness time."""
    formula = parse(TRAVERSE, ROBOT)
    steps = traj.shape[0] * traj.shape[1]
    compiled = compile_atoms(atoms(formula), ROBOT)
    fast = best_time(lambda: robustness(formula, ROBOT, traj), repeat)
    atoms_time = best_time(lambda: compiled.robustness(traj), repeat)
    boolean = best_time(lambda: satisfies(formula, ROBOT, traj), repeat)
    smooth = best_time(lambda: smooth_robustness(formula, ROBOT, traj, 50.0), repeat)
    print(f"full batch ({steps} trajectory-steps):")
    print(row("robustness, O(T) recurrences", fast, steps))
    print(row("  of which the atoms (3 norms)", atoms_time, steps))
    print(row("satisfies (Boolean)", boolean, steps))
    print(row("smooth robustness (beta = 50)", smooth, steps))
    return fast


def same_subset(traj: np.ndarray, repeat: int) -> tuple[float, float]:
    """Recurrences and naive definition on identical data; returns both end-to-end times."""
    formula = parse(TRAVERSE, ROBOT)
    steps = traj.shape[0] * traj.shape[1]
    fast = best_time(lambda: robustness(formula, ROBOT, traj), repeat)
    naive = best_time(lambda: robustness_naive(formula, ROBOT, traj), 1)
    # Both first evaluate the atoms identically; time the temporal operators on their own too.
    leaves, shape = prepare(formula, ROBOT, traj, boolean=False)
    temporal_fast = best_time(lambda: evaluate(formula, leaves, ROBUST, shape), repeat)
    temporal_naive = best_time(lambda: naive_values(formula, leaves, shape), 1)
    same = np.array_equal(robustness(formula, ROBOT, traj), robustness_naive(formula, ROBOT, traj))
    print(f"first {traj.shape[0]} trajectories, same data for both ({steps} trajectory-steps):")
    print(row("robustness, O(T) recurrences", fast, steps))
    print(row("robustness, naive nested max/min, O(T^2)", naive, steps))
    print(row("temporal operators only, recurrences", temporal_fast, steps))
    print(row("temporal operators only, naive", temporal_naive, steps))
    print(
        f"  ratio naive / recurrences: {naive / fast:.1f}x end to end, "
        f"{temporal_naive / temporal_fast:.1f}x for the temporal operators (values equal: {same})"
    )
    return fast, naive


def row(label: str, seconds: float, steps: int) -> str:
    return f"  {label:<44} {seconds * 1e3:9.1f} ms  {seconds / steps * 1e9:8.1f} ns/step"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--subset", type=int, default=128)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    rng = np.random.default_rng(args.seed)
    traj = rng.uniform(-0.5, 0.5, size=(args.batch, args.steps, ROBOT.dim))
    print(f"formula: {TRAVERSE}")
    print(f"trajectories: {args.batch} x {args.steps} steps x {ROBOT.dim} dims (float64)")
    fast_all = full_batch(traj, args.repeat)
    _, naive = same_subset(traj[: args.subset], args.repeat)
    scale = args.batch / min(args.subset, args.batch)
    print(
        f"full batch, naive ESTIMATED by scaling the subset's time by {scale:g} (linear in the "
        f"batch): {naive * scale:.2f} s vs {fast_all:.2f} s, ratio {naive * scale / fast_all:.1f}x"
    )


if __name__ == "__main__":
    main()
