"""Environment steps per second of the worlds, raw and FSPA-wrapped, single and 2 async workers.

    .venv/bin/python bench/sim.py [--steps 2000] [--repeats 5] [--async-steps 2000] [--wall]

The wrapper's overhead is reported against the raw world measured in the same run, on the same
pre-drawn action sequence (the raw world is ``gym.make(world_id)``; the wrapped one is the same
chain under :class:`skillbank.sim.FSPAEnv`, so the difference is the wrapper alone). Single-env
rates count the stepping thread's CPU time (``time.thread_time``) by default: on a machine
shared with other work, wall time also counts the time the thread waited for a core, which
falls on the two sides unevenly; ``--wall`` times them by the wall clock instead.
"""

from __future__ import annotations

import argparse
import functools
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from skillbank.sim import fspa_env_factory

CASES: list[tuple[str, str]] = [
    ("skillbank/GridWorld-v0", "F r & F g"),
    ("skillbank/Plates-v0", "F(psi_r & F(psi_g & F psi_b))"),
    ("skillbank/Plates-v0", "(hand_in_sight -> F psi_h) U psi_b"),
    ("skillbank/PlatesEE-v0", "F(psi_r & F(psi_g & F psi_b))"),
    ("skillbank/PlatesEE-v0", "(hand_in_sight -> F psi_h) U psi_b"),
]


def paired_rates(
    raw: Callable[[], gym.Env[Any, Any]],
    wrapped: Callable[[], gym.Env[Any, Any]],
    steps: int,
    repeats: int,
    clock: Callable[[], float] = time.thread_time,
) -> tuple[float, float]:
    """Best steps/s of the raw and the wrapped env, timed by ``clock`` in alternating chunks of
    the same pre-drawn actions, so that load from other processes hits both alike."""
    envs = [raw(), wrapped()]
    envs[0].action_space.seed(0)
    actions = [envs[0].action_space.sample() for _ in range(steps)]
    best = [0.0, 0.0]
    for _ in range(repeats):
        for i, env in enumerate(envs):
            env.reset(seed=0)
            start = clock()
            for action in actions:
                _, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    env.reset()
            best[i] = max(best[i], steps / (clock() - start))
    for env in envs:
        env.close()
    return best[0], best[1]


def async_rate(make: Callable[[], gym.Env[Any, Any]], steps: int, workers: int = 2) -> float:
    """Env steps per second (summed over workers) of an AsyncVectorEnv (autoreset inside)."""
    vec = gym.vector.AsyncVectorEnv([make] * workers)
    vec.action_space.seed(0)
    actions = [vec.action_space.sample() for _ in range(steps)]
    vec.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        vec.step(action)
    elapsed = time.perf_counter() - start
    vec.close()
    return steps * workers / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--async-steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5, help="alternating timing rounds")
    parser.add_argument(
        "--wall", action="store_true", help="single-env rates by wall clock, not CPU time"
    )
    args = parser.parse_args()
    header = (
        f"{'world':24} {'spec':36} {'raw/s':>9} {'wrapped/s':>10} {'overhead':>9} "
        f"{'async raw/s':>12} {'async wrap/s':>13}"
    )
    print(header)
    print("-" * len(header))
    for world_id, spec in CASES:
        raw = functools.partial(gym.make, world_id)
        wrapped = fspa_env_factory(world_id, spec)
        clock = time.perf_counter if args.wall else time.thread_time
        r_raw, r_wrap = paired_rates(raw, wrapped, args.steps, args.repeats, clock)
        overhead = (1.0 / r_wrap - 1.0 / r_raw) * r_raw  # extra time per step / raw step time
        a_raw = async_rate(raw, args.async_steps)
        a_wrap = async_rate(wrapped, args.async_steps)
        print(
            f"{world_id:24} {spec:36} {r_raw:9.0f} {r_wrap:10.0f} {overhead:9.1%} "
            f"{a_raw:12.0f} {a_wrap:13.0f}"
        )
    print(
        f"(numpy {np.__version__}; single-env rates are the best of {args.repeats} alternating "
        f"rounds by {'wall clock' if args.wall else 'CPU time'}; "
        "overhead = wrapped step time / raw step time - 1)"
    )


if __name__ == "__main__":
    main()
