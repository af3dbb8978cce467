"""Benchmark: a robot training resumed from a checkpoint against the same training uninterrupted.

Run::

    .venv/bin/python bench/resume.py --budget 4000 --every 2000 --episodes 200

SAC with the zoo's settings (``PLATES_SAC``, the thesis' 300-200-100 networks) on
``reach_green`` = ``F psi_g`` in PlatesEE-v0, trained twice on one seed: once uninterrupted
(saving checkpoints every ``--every`` steps, as a training job does), once stopped right after
its first checkpoint and resumed from that checkpoint's bytes in a fresh model. It prints the
largest difference between the two runs' weights, whether their replay buffers and return
curves are equal, and a ``--episodes``-episode validation of both skills (the registry's
seeded episodes) with whether every episode's outcome is the same; and what a checkpoint
costs: its size and the time to build and encode it, against the run's training time.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from skillbank.compose.package import skill_policy_bytes
from skillbank.compose.validate_rollouts import rollout_chunk
from skillbank.skills import sb3_checkpoint
from skillbank.skills.checkpoint import TrainerState, decode_state
from skillbank.skills.config import PLATES_SAC, SACConfig
from skillbank.skills.skill import to_bundle, train_skill

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from memory_checkpoints import Interrupted, Memory

WORLD = "skillbank/PlatesEE-v0"
SPEC = "F psi_g"


BUILD_SECONDS: list[float] = []
_build = sb3_checkpoint.sb3_state


def _timed_build(*args: Any) -> TrainerState:
    t = time.perf_counter()
    state = _build(*args)
    BUILD_SECONDS.append(time.perf_counter() - t)
    return state


sb3_checkpoint.sb3_state = _timed_build  # the callback reads the module's name at each save


def outcomes(skill: Any, episodes: int) -> list[tuple[int, bool, int]]:
    policy = skill_policy_bytes(to_bundle(skill, "reach_green"))
    seeds = [100_000 + i for i in range(episodes)]  # the registry's validation seeds
    return [(e.seed, e.satisfied, e.length) for e in rollout_chunk(policy, seeds, 8, 0)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--budget", type=int, default=4000)
    parser.add_argument("--every", type=int, default=2000)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    config = SACConfig(budget=args.budget, seed=args.seed, eval_episodes=10, **PLATES_SAC)

    whole_ckpt = Memory(args.every)
    start = time.perf_counter()
    whole = train_skill(WORLD, SPEC, config, checkpoints=whole_ckpt)
    whole_s = time.perf_counter() - start
    first = Memory(args.every)
    with contextlib.suppress(Interrupted):
        train_skill(WORLD, SPEC, config, progress=first.stop_after(), checkpoints=first)
    at = decode_state(first.saved[0]).step
    torch.manual_seed(999)  # what the stopped run left in the generators must not matter
    np.random.seed(999)
    resumed = train_skill(WORLD, SPEC, config, checkpoints=Memory(args.every, start=first.saved[0]))

    mine, theirs = resumed.critic.state_dict(), whole.critic.state_dict()
    diff = max(float(np.max(np.abs(np.asarray(mine[k]) - np.asarray(theirs[k])))) for k in theirs)
    if resumed.actor is not None and whole.actor is not None:
        a, b = resumed.actor.state_dict(), whole.actor.state_dict()
        diff = max(diff, *(float(np.max(np.abs(np.asarray(a[k]) - np.asarray(b[k])))) for k in b))
    same_replay = all(
        np.array_equal(getattr(resumed.replay, n), getattr(whole.replay, n))
        for n in ("obs", "actions", "rewards", "next_obs", "fspa_q", "fspa_next_q")
    )
    print(f"SAC (PLATES_SAC) on {SPEC}, {args.budget} steps, seed {args.seed}")
    print(f"uninterrupted: {whole_s:.1f} s, {len(whole_ckpt.saved)} checkpoint(s)")
    print(f"resumed from the checkpoint at step {at}")
    print(f"largest weight difference (critics and actor): {diff:.3g}")
    print(
        f"replay buffers equal: {same_replay}; return curves equal: "
        f"{resumed.record.return_curve == whole.record.return_curve}"
    )
    sizes = [len(data) / 2**20 for data in whole_ckpt.saved]
    n = len(whole_ckpt.saved)
    cost = float(np.mean(whole_ckpt.seconds)) + float(np.mean(BUILD_SECONDS[:n]))
    print(
        f"checkpoints: {sizes[0]:.1f} to {sizes[-1]:.1f} MiB, {cost:.2f} s each to build and "
        f"encode ({cost * n / whole_s:.1%} of the run's wall time)"
    )
    a, b = outcomes(resumed, args.episodes), outcomes(whole, args.episodes)
    print(
        f"validation of {args.episodes} episodes: resumed {sum(o[1] for o in a)}/{args.episodes}, "
        f"uninterrupted {sum(o[1] for o in b)}/{args.episodes}; per-episode outcomes identical: "
        f"{a == b}"
    )


if __name__ == "__main__":
    main()
