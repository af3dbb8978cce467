"""Benchmark: SAC on the plates worlds until 90% success (the thesis' sec 6.6.2 skills).

Run (long; one CPU thread)::

    .venv/bin/python bench/train_plates.py --tasks traverse,interrupt,joint --budget 200000

For each task it trains SAC (300-200-100 by default) on the FSPA-augmented world in chunks of
``--chunk`` steps, evaluates the deterministic policy on ``--eval-episodes`` fresh episodes of the
plain env (no curriculum, no random automaton reset, no penalty) after each chunk, and stops at
``--target`` success or at ``--budget``. It prints, per task: the budget needed (or reached),
the wall time, the success rate, and the baseline measured in the same run: a uniformly random
policy's success rate on the same evaluation episodes, and the training throughput as a ratio of
the raw world's step rate.

The evaluation of each chunk runs in a second process on the checkpoint's stored actor while the
next chunk trains (``--no-background-eval`` evaluates inline, between chunks); ``--trainer sbx``
trains with SBX (``pip install sbx-rl``; ``bench/sbx_sac.py``) instead of SB3, and
``--per-transition`` relabels one transition at a time, as before the batching (the same
learning; to measure against).

The SAC options are the fields of :class:`skillbank.skills.config.SACConfig`, with its defaults
and documentation (``--help``); ``bench/train_zoo.sh`` passes the zoo's settings.

Tasks: ``traverse`` = F(psi_r & F(psi_g & F psi_b)) and ``interrupt`` =
(hand_in_sight -> F psi_h) U psi_b on PlatesEE-v0; ``joint`` = traverse on Plates-v0 (joint
velocity control).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from skillbank.skills.bundle import save_bundle
from skillbank.skills.config import SACConfig
from skillbank.skills.config_args import add_config_arguments, config_from_args
from skillbank.skills.record import TrainingRecord
from skillbank.skills.sb3 import build_model, evaluate, make_env, sb3_parts
from skillbank.skills.sb3_progress import progress_callback
from skillbank.skills.skill import TrainedSkill, build_fspa, to_bundle, world_spaces

_EE, _JOINTS = "skillbank/PlatesEE-v0", "skillbank/Plates-v0"
_TRAVERSE = "F(psi_r & F(psi_g & F psi_b))"
_INTERRUPT = "(hand_in_sight -> F psi_h) U psi_b"
#: The zoo's tasks: end-effector control by task name, joint control with a ``_joints`` suffix.
TASKS = {
    "traverse": (_EE, _TRAVERSE),
    "interrupt": (_EE, _INTERRUPT),
    "reach_green": (_EE, "F psi_g"),
    "reach_red": (_EE, "F psi_r"),
    "reach_blue": (_EE, "F psi_b"),
    "reach_hand": (_EE, "F psi_h"),
    "traverse_joints": (_JOINTS, _TRAVERSE),
    "interrupt_joints": (_JOINTS, _INTERRUPT),
    "reach_green_joints": (_JOINTS, "F psi_g"),
    "joint": (_JOINTS, _TRAVERSE),  # the older name of traverse_joints
}


class _RandomPolicy:
    """The baseline: uniformly random actions, with SB3's ``predict`` signature."""

    def __init__(self, space: Any, seed: int) -> None:
        self.space = space
        self.space.seed(seed)

    def predict(self, obs: Any, deterministic: bool = True) -> tuple[Any, None]:
        return self.space.sample(), None


def _raw_steps_per_second(world_id: str, steps: int = 500) -> float:
    import gymnasium as gym

    env = gym.make(world_id)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    env.close()
    return steps / (time.perf_counter() - start)


def sbx_model(model: Any) -> bool:
    """Whether ``model`` is an SBX (JAX) model."""
    return type(model).__module__.startswith("sbx")


def model_parts(model: Any, fspa: Any, config: SACConfig) -> tuple[Any, Any, Any]:
    """The critic, actor and replay a skill keeps of ``model`` (SB3 or SBX).

    Building the torch networks draws their initial weights from torch's global generator,
    which SAC's action sampling also draws from: the generator's state is restored, so taking
    a checkpoint's parts leaves the training run as it would have been without.
    """
    with torch.random.fork_rng(devices=[]):
        if sbx_model(model):
            from sbx_sac import sbx_parts

            return sbx_parts(model, fspa, config)
        return sb3_parts(model, fspa, config)


def save_skill(
    parts: tuple[Any, Any, Any],
    task: str,
    fspa: Any,
    config: SACConfig,
    history: list[dict[str, Any]],
    wall: float,
    out_dir: Path,
) -> Path:
    """The trained model as a skill bundle (what ``train_skill`` would have returned)."""
    world_id, spec = TASKS[task]
    critic, actor, replay = parts
    last = history[-1]  # the checkpoint being saved is the one evaluated last
    record = TrainingRecord(
        algorithm=config.algorithm,
        budget=int(last["steps"]),
        wall_time_s=wall,
        eval_episodes=config.eval_episodes,
        eval_success_rate=float(last["success"]),
        eval_mean_return=float(last["return"]),
        metrics={"train_time_s": float(last["wall_s"])},
    )
    obs_space, act_space, env = world_spaces(world_id)
    env.close()
    skill = TrainedSkill(
        spec,
        world_id,
        fspa.signature,
        fspa,
        critic,
        actor,
        replay,
        config,
        record,
        obs_space,
        act_space,
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{task}.zip"
    save_bundle(to_bundle(skill, task), path)
    return path


class _ActorPolicy:
    """A stored actor with SB3's ``predict`` signature, on the augmented observation."""

    def __init__(self, actor: Any, n_q: int) -> None:
        self.actor, self.n_q = actor, n_q

    def predict(self, obs: Any, deterministic: bool = True) -> tuple[Any, None]:
        q = np.array([int(np.argmax(obs[-self.n_q :]))])
        return self.actor.act(obs[None, : -self.n_q], q)[0], None


_WORKER: dict[str, Any] = {}


def _eval_worker_start(world_id: str, spec: str, config: dict[str, Any], episodes: int) -> None:
    torch.set_num_threads(1)
    _, _, fspa = build_fspa(world_id, spec)
    cfg = SACConfig.from_dict(config)
    _WORKER.update(fspa=fspa, env=make_env(world_id, fspa, cfg, training=False), n=episodes)


def _eval_worker_run(
    kind: str, arch: dict[str, Any], tensors: dict[str, Any]
) -> tuple[float, float]:
    from skillbank.skills.actors import actor_from_arrays

    policy = _ActorPolicy(actor_from_arrays(kind, arch, tensors), int(_WORKER["fspa"].encoding_dim))
    rate, mean_ret, _ = evaluate(policy, _WORKER["env"], _WORKER["n"], 10_000)
    return rate, mean_ret


class BackgroundEvaluation:
    """The chunks' evaluations in a second process, on the other core, while training goes on.

    It evaluates the checkpoint's stored actor (the mean action SB3's deterministic ``predict``
    takes) on the same seeded episodes as the inline evaluation.
    """

    def __init__(self, world_id: str, spec: str, config: SACConfig, episodes: int) -> None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.pool = ProcessPoolExecutor(
            1,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_eval_worker_start,
            initargs=(world_id, spec, config.to_dict(), episodes),
        )

    def submit(self, actor: Any) -> Any:
        return self.pool.submit(_eval_worker_run, actor.kind, actor.arch(), actor.state_dict())

    def close(self) -> None:
        self.pool.shutdown(cancel_futures=True)


def run_task(task: str, args: argparse.Namespace) -> dict[str, Any]:
    """Train one task in chunks until the target success; return its figures."""
    world_id, spec = TASKS[task]
    _, _, fspa = build_fspa(world_id, spec)
    config = config_from_args(SACConfig, args)
    train_env = make_env(world_id, fspa, config)
    eval_env = make_env(world_id, fspa, config, training=False)
    baseline, _, _ = evaluate(
        _RandomPolicy(eval_env.action_space, args.seed), eval_env, args.eval_episodes, 10_000
    )
    if args.trainer == "sbx":
        from sbx_sac import build_sbx_model

        model = build_sbx_model(config, train_env)
    else:
        model = build_model(config, train_env)
    if args.per_transition and hasattr(model.replay_buffer, "batched"):
        model.replay_buffer.batched = False  # today's path before the batching, to compare
    start = time.perf_counter()
    steps, history, reached = 0, [], None
    best, saved = -1.0, None
    background = (
        BackgroundEvaluation(world_id, spec, config, args.eval_episodes)
        if (args.background_eval)
        else None
    )
    pending: tuple[int, float, Any, Any] | None = None

    def settle(at: int, train_wall: float, parts: Any, rate: float, mean_ret: float) -> bool:
        nonlocal best, saved
        history.append({"steps": at, "wall_s": train_wall, "success": rate, "return": mean_ret})
        print(
            f"  {task:9s} steps {at:7d}  train wall {train_wall:7.0f}s  "
            f"success {rate:5.2f}  eval return {mean_ret:6.2f}",
            flush=True,
        )
        if args.save_skills and rate > best:
            # The best evaluated checkpoint is kept, not the last: a later chunk may unlearn.
            best = rate
            saved = save_skill(
                parts(), task, fspa, config, history, train_wall, Path(args.save_skills)
            )
            print(f"  {task}: best so far, skill bundle written to {saved}", flush=True)
        return rate >= args.target

    while steps < args.budget:
        chunk = min(args.chunk, args.budget - steps)
        callback = progress_callback(chunk, None, False)
        model.learn(total_timesteps=chunk, callback=callback, reset_num_timesteps=False)
        steps += chunk
        train_wall = time.perf_counter() - start
        if background is None:
            rate, mean_ret, _ = evaluate(model, eval_env, args.eval_episodes, 10_000)
            if settle(steps, train_wall, lambda: model_parts(model, fspa, config), rate, mean_ret):
                reached = steps
                break
            continue
        # the previous checkpoint was evaluated while this chunk trained
        snapshot = model_parts(model, fspa, config)
        if pending is not None:
            at, wall_at, parts, future = pending
            pending = None
            if settle(at, wall_at, lambda p=parts: p, *future.result()):
                reached, steps = at, at  # the chunk trained since is not part of the run
                break
        pending = (steps, train_wall, snapshot, background.submit(snapshot[1]))
    if pending is not None:
        at, wall_at, parts, future = pending
        if settle(at, wall_at, lambda p=parts: p, *future.result()):
            reached = at
    if background is not None:
        background.close()
    wall = time.perf_counter() - start
    train_env.close()
    eval_env.close()
    return {
        "task": task,
        "world": world_id,
        "spec": spec,
        "budget_needed": reached,
        "steps_run": steps,
        "wall_s": wall,
        "final_success": history[-1]["success"] if history else 0.0,
        "best_success": max((h["success"] for h in history), default=0.0),
        "random_success": baseline,
        "train_steps_per_s": steps / wall,
        "raw_world_steps_per_s": _raw_steps_per_second(world_id),
        "history": history,
        "config": config.to_dict(),
        "trainer": args.trainer,
    }


def build_parser() -> argparse.ArgumentParser:
    """The bench's own options, then one option per :class:`SACConfig` field."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", default="traverse,interrupt,joint")
    parser.add_argument("--chunk", type=int, default=10_000, help="steps between evaluations")
    parser.add_argument("--target", type=float, default=0.9)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (be polite)")
    parser.add_argument(
        "--trainer", choices=("sb3", "sbx"), default="sb3", help="SAC by SB3 or by SBX (JAX)"
    )
    parser.add_argument("--json", default=None, help="also write the figures to this file")
    parser.add_argument(
        "--background-eval",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="evaluate each chunk in a second process while the next chunk trains",
    )
    parser.add_argument(
        "--per-transition",
        action="store_true",
        help="relabel one transition at a time (the path before batching; same learning)",
    )
    parser.add_argument(
        "--save-skills", default=None, help="write each trained skill as DIR/<task>.zip"
    )
    # every field of the SAC config, with its default (``--budget`` is the most steps per task)
    add_config_arguments(parser, SACConfig)
    return parser


def main() -> None:
    args = build_parser().parse_args()
    torch.set_num_threads(args.threads)
    print(f"train_plates: {vars(args)}", flush=True)
    results = [run_task(task, args) for task in args.tasks.split(",")]
    print(
        "\ntask       world          budget needed  steps run   wall s  success  random  "
        "train/raw step rate"
    )
    for r in results:
        needed = str(r["budget_needed"]) if r["budget_needed"] is not None else "not reached"
        ratio = r["train_steps_per_s"] / r["raw_world_steps_per_s"]
        print(
            f"{r['task']:10s} {r['world'].split('/')[-1]:14s} {needed:>13s}  {r['steps_run']:9d}  "
            f"{r['wall_s']:7.0f}  {r['final_success']:7.2f}  {r['random_success']:6.2f}  "
            f"{r['train_steps_per_s']:.0f}/{r['raw_world_steps_per_s']:.0f} = {ratio:.4f}"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2, default=float)


if __name__ == "__main__":
    main()
