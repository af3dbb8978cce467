"""Environment steps per second of the worlds, raw and FSPA-wrapped, single and 2 async workers.

    .venv/bin/python bench/sim.py [--steps 2000] [--repeats 5] [--async-steps 2000] [--wall]
                                  [--world-layer-only]

First the world layer's own cost per step (``skillbank.worlds.WorldEnv`` against the env it
wraps, made as the world layer makes it, on the same actions): on the grid world, FrozenLake
8x8 (a Discrete observation turned into coordinates) and, with panda-gym installed, the panda
world (a Dict observation with three constants added).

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
import importlib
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


def _frozen_lake() -> Any:
    from skillbank.worlds import WorldDefinition

    return WorldDefinition.from_mapping(
        {
            "id": "bench/FrozenLake8x8-v1",
            "env": "FrozenLake-v1",
            "kwargs": {"map_name": "8x8", "is_slippery": True},
            "episode_steps": 200,
            "observation": {"grid": [8, 8]},
            "fields": {"row": 0, "col": 1},
            "predicates": {"goal": "row > 6.5 & col > 6.5"},
        }
    )


def world_layer_cases() -> list[tuple[str, Callable[[], Any], Callable[[], Any]]]:
    """(name, the env the world layer wraps, made as it makes it; the world's env)."""
    from skillbank.sim.gridworld import GridWorldEnv
    from skillbank.worlds import get_world, known_worlds

    lake = _frozen_lake()
    cases: list[tuple[str, Callable[[], Any], Callable[[], Any]]] = [
        ("skillbank/GridWorld-v0", GridWorldEnv, get_world("grid").make),
        (
            "FrozenLake-v1 8x8",
            functools.partial(
                gym.make,
                "FrozenLake-v1",
                map_name="8x8",
                is_slippery=True,
                max_episode_steps=200,
                disable_env_checker=True,
            ),
            get_world(lake).make,
        ),
    ]
    if "panda/Reach-v3" in [w.id for w in known_worlds()]:
        panda = get_world("panda/Reach-v3")
        for module in panda.definition.imports:  # they register the env
            importlib.import_module(module)
        cases.append(
            (
                "panda/Reach-v3",
                functools.partial(
                    gym.make,
                    panda.definition.env,
                    max_episode_steps=panda.definition.episode_steps,
                    disable_env_checker=True,
                    **panda.definition.kwargs,
                ),
                panda.make,
            )
        )
    return cases


def world_layer_table(steps: int, repeats: int, clock: Callable[[], float]) -> None:
    """The world layer's own cost per step: its env against the env it wraps."""
    header = (
        f"{'world layer':24} {'raw us/step':>12} {'world us/step':>14} {'added us':>9} {'added':>7}"
    )
    print(header)
    print("-" * len(header))
    for name, raw, world in world_layer_cases():
        r_raw, r_world = paired_rates(raw, world, steps, repeats, clock)
        added = 1e6 / r_world - 1e6 / r_raw
        print(
            f"{name:24} {1e6 / r_raw:12.2f} {1e6 / r_world:14.2f} {added:9.2f} "
            f"{added * r_raw / 1e6:7.1%}"
        )
    print()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--async-steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5, help="alternating timing rounds")
    parser.add_argument(
        "--wall", action="store_true", help="single-env rates by wall clock, not CPU time"
    )
    parser.add_argument(
        "--world-layer-only", action="store_true", help="only the world layer's cost per step"
    )
    args = parser.parse_args()
    clock = time.perf_counter if args.wall else time.thread_time
    world_layer_table(args.steps, args.repeats, clock)
    if args.world_layer_only:
        return
    header = (
        f"{'world':24} {'spec':36} {'raw/s':>9} {'wrapped/s':>10} {'overhead':>9} "
        f"{'async raw/s':>12} {'async wrap/s':>13}"
    )
    print(header)
    print("-" * len(header))
    for world_id, spec in CASES:
        raw = functools.partial(gym.make, world_id)
        wrapped = fspa_env_factory(world_id, spec)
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
