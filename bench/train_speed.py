"""Benchmark: training steps/s on the plates, today's path against the faster ones, interleaved.

Run (a few minutes; SBX is optional, ``pip install sbx-rl``)::

    .venv/bin/python bench/train_speed.py --task traverse --rounds 5 --block 200

Every variant trains SAC with the zoo's settings (``PLATES_SAC``: 300-200-100, batch 256, one
gradient step per environment step, counterfactual automaton states, one hindsight copy,
shaping) on the same task and seed, one model per variant, all in this process. After the
random-action warm-up (``learning_starts``) and ``--warmup`` learning steps (SBX compiles its
update then), the variants take turns: each round every variant trains ``--block`` more steps,
timed, so a load change on a shared machine falls on all of them alike. It prints each
variant's median steps/s with its range over the rounds, and its ratio to ``sb3 per-transition``
(today's path) and to ``sb3 batched`` (SBX beside SB3 on the same buffer) per round, as median
and range.

Variants:

* ``sb3 per-transition``: today's path, relabelling one transition at a time, SB3's update,
  one torch thread;
* ``sb3 batched``: counterfactual and hindsight steps read and written in batches;
* ``lean``: the defaults: batched, and the lean update (``SACConfig.update``,
  :mod:`skillbank.skills.sb3_sac`), one thread;
* ``lean 2 threads``: the same with two torch threads (on a 2-core machine shared with other
  work its threads wait on each other: measure it there);
* ``lean bf16``: the lean update with the hidden layers' products in bfloat16
  (``update="lean_bf16"``), one thread;
* ``sb3 batched 2 threads`` and ``lean bf16 2 threads`` (``--two-threads``): SB3's update and
  the bfloat16 one on two threads;
* ``sbx batched``: SBX's SAC (JAX) with the same networks and the same buffer; JAX's CPU
  threads are set by ``--jax-threads`` (XLA flags, before JAX loads).

The batched buffer stores what the per-transition one stores, bit for bit
(``tests/skills/test_sb3_buffer.py``), and the lean update with SB3's Adam is SB3's update bit
for bit (``tests/skills/test_sb3_sac.py``): what differs in what is learned is the fused Adam's
rounding, which ``bench/train_plates.py`` compares on learning curves.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import time
from typing import Any


def _configure_jax(threads: int) -> None:
    flags = os.environ.get("XLA_FLAGS", "")
    if threads == 1:
        flags += " --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    os.environ["XLA_FLAGS"] = flags.strip()
    os.environ.setdefault("JAX_PLATFORMS", "cpu")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", default="traverse")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--block", type=int, default=200, help="timed steps per turn")
    parser.add_argument("--warmup", type=int, default=200, help="untimed learning steps")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jax-threads", type=int, default=1, choices=(1, 2))
    parser.add_argument("--no-sbx", action="store_true")
    parser.add_argument(
        "--two-threads", action="store_true", help="also time SB3 with two torch threads"
    )
    args = parser.parse_args()
    with_sbx = not args.no_sbx and importlib.util.find_spec("sbx") is not None
    if with_sbx:
        _configure_jax(args.jax_threads)

    import torch
    from train_plates import TASKS

    from skillbank.skills.config import PLATES_SAC, SACConfig
    from skillbank.skills.sb3 import build_model, make_env
    from skillbank.skills.skill import build_fspa

    world_id, spec = TASKS[args.task]
    _, _, fspa = build_fspa(world_id, spec)
    # (name, batched buffer, torch threads, SACConfig overrides); "today" is the first
    sb3_variants: list[tuple[str, bool, int, dict[str, Any]]] = [
        ("sb3 per-transition", False, 1, {"update": "sb3"}),
        ("sb3 batched", True, 1, {"update": "sb3"}),
        ("lean", True, 1, {}),
        ("lean 2 threads", True, 2, {}),
        ("lean bf16", True, 1, {"update": "lean_bf16"}),
    ]
    if args.two_threads:
        sb3_variants.append(("sb3 batched 2 threads", True, 2, {"update": "sb3"}))
        sb3_variants.append(("lean bf16 2 threads", True, 2, {"update": "lean_bf16"}))
    variants: dict[str, tuple[Any, int, SACConfig]] = {}
    for name, batched, threads, overrides in sb3_variants:
        config = SACConfig(budget=10**6, seed=args.seed, **{**PLATES_SAC, **overrides})
        model = build_model(config, make_env(world_id, fspa, config))
        model.replay_buffer.batched = batched
        variants[name] = (model, threads, config)
    if with_sbx:
        from sbx_sac import build_sbx_model

        config = SACConfig(budget=10**6, seed=args.seed, **PLATES_SAC)
        variants[f"sbx batched (jax {args.jax_threads} thread)"] = (
            build_sbx_model(config, make_env(world_id, fspa, config)),
            1,
            config,
        )
    rates: dict[str, list[float]] = {name: [] for name in variants}

    def turn(name: str, steps: int, first: bool) -> float:
        model, threads, _ = variants[name]
        torch.set_num_threads(threads)
        t0 = time.perf_counter()
        model.learn(total_timesteps=steps, reset_num_timesteps=first)
        return steps / (time.perf_counter() - t0)

    for name, (_, _, config) in variants.items():
        turn(name, config.learning_starts + args.warmup, True)
        print(f"warmed up: {name}", flush=True)
    for r in range(args.rounds):
        for name in variants:
            rates[name].append(turn(name, args.block, False))
        line = "  ".join(f"{n}: {v[-1]:.1f}" for n, v in rates.items())
        print(f"round {r + 1}: {line}", flush=True)
    base = rates["sb3 per-transition"]
    same_path = rates["sb3 batched"]
    print(f"\n{args.task} on {world_id}, seed {args.seed}, {args.rounds} rounds of {args.block}")
    print(
        f"{'variant':34s} {'steps/s median (range)':>24s} {'x today median (range)':>24s} "
        f"{'x sb3 batched':>18s}"
    )
    for name, values in rates.items():
        ratios = [v / b for v, b in zip(values, base, strict=True)]
        versus = [v / b for v, b in zip(values, same_path, strict=True)]
        print(
            f"{name:34s} {statistics.median(values):8.1f} ({min(values):5.1f}-{max(values):5.1f})"
            f"      {statistics.median(ratios):6.2f} ({min(ratios):.2f}-{max(ratios):.2f})"
            f"   {statistics.median(versus):5.2f} ({min(versus):.2f}-{max(versus):.2f})"
        )


if __name__ == "__main__":
    main()
