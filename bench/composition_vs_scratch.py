"""Benchmark: the seed's Figure 6.5 on the plates world, composition against learning from scratch.

Run (long)::

    .venv/bin/python bench/composition_vs_scratch.py --skill-budget 30000 --updates 8000

1. learns ``traverse`` and ``interrupt`` with SAC on the FSPA-augmented ``PlatesEE-v0``
   (or loads them from ``--cache``), and records the wall time;
2. composes ``traverse & interrupt`` by ``max`` and by ``average``: an actor is extracted from
   the frozen composed critic on the skills' replay observations for ``--updates`` updates,
   with no new exploration, evaluated at ``--points`` checkpoints;
3. learns the conjunction from scratch with SAC and with DDPG on the product automaton for
   ``--scratch-factor`` times that many updates (one update per environment step), evaluated
   at the same number of checkpoints, with the same reward shaping as the skills.

Every policy is evaluated the same way: packaged as a policy bundle and validated by
``skillbank.compose.validate`` on ``--eval-episodes`` seeded episodes. Prints the table
(success after the composition's budget against from scratch after ``--scratch-factor`` times
it) and the wall time of each part; writes the curves as PNG and JSON under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from skillbank.automata.acceptance import Acceptance
from skillbank.automata.product import product
from skillbank.compose.critic import ComposedCritic
from skillbank.compose.extract import ExtractionConfig, extract_actor
from skillbank.compose.package import PolicyComponent, policy_bundle_bytes
from skillbank.compose.validate import ValidationOptions, validate_policy
from skillbank.skills.actors import Actor
from skillbank.skills.bundle import load_bundle, save_bundle
from skillbank.skills.config import PLATES_SAC, DDPGConfig, SACConfig
from skillbank.skills.skill import TrainedSkill, skill_from_bundle, to_bundle, train_skill

SPECS = {
    "traverse": "F(psi_r & F(psi_g & F psi_b))",
    "interrupt": "(hand_in_sight -> F psi_h) U psi_b",
}


def _success(policy: bytes, episodes: int) -> float:
    options = ValidationOptions(episodes=episodes, seed=10_000, exact=False, keep_trajectories=0)
    return validate_policy(policy, options).success_rate


def _policy(skills: list[TrainedSkill], names: list[str], actor: Actor, method: str) -> bytes:
    return policy_bundle_bytes(
        formula="traverse & interrupt",
        acceptance=Acceptance.all(2),
        method=method,
        alpha=1.0,
        world_id=skills[0].world_id,
        action_space=skills[0].action_space,
        components=[
            PolicyComponent(n, 1, s.fspa, s.critic) for n, s in zip(names, skills, strict=True)
        ],
        actor=actor,
    )


def learn_skills(
    args: argparse.Namespace, names: list[str] | None = None
) -> tuple[list[TrainedSkill], dict[str, float]]:
    skills, times = [], {}
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    for name in names or list(SPECS):
        spec = SPECS[name]
        path = cache / f"{name}_{args.world.split('/')[-1]}_{args.skill_budget}.zip"
        if args.skills and (Path(args.skills) / f"{name}.zip").exists():
            path = Path(args.skills) / f"{name}.zip"  # e.g. from bench/train_plates.py
        start = time.perf_counter()
        if path.exists():
            skill = skill_from_bundle(load_bundle(path))
            print(f"  {name}: loaded from {path}")
        else:
            config = SACConfig(budget=args.skill_budget, seed=args.seed, **PLATES_SAC)
            skill = train_skill(args.world, spec, config, show_progress_bar=False)
            save_bundle(to_bundle(skill, name), path)
        # a cached skill reports the wall time its training took
        times[name] = skill.record.wall_time_s if path.exists() else time.perf_counter() - start
        rate = skill.record.eval_success_rate
        steps = skill.record.budget
        print(f"  {name}: SAC {steps} steps, {times[name]:.0f} s, success {rate}")
        skills.append(skill)
    return skills, times


def compose_curves(
    skills: list[TrainedSkill], args: argparse.Namespace
) -> dict[str, dict[str, Any]]:
    names = list(SPECS)
    prod = product([s.fspa for s in skills], Acceptance.all(2))
    observations = np.concatenate([s.replay.obs for s in skills])
    space = skills[0].action_space
    out = {}
    for method in ("max", "average"):
        critic = ComposedCritic([s.critic for s in skills], prod, method)
        curve: list[tuple[int, float]] = []

        def checkpoint(
            step: int, actor: Any, c: list[tuple[int, float]] = curve, m: str = method
        ) -> None:
            every = max(1, args.updates // args.points)
            if step % every == 0 or step == args.updates:
                c.append((step, _success(_policy(skills, names, actor, m), args.eval_episodes)))
                print(f"    {m}: {step} updates, success {c[-1][1]:.2f}", flush=True)

        start = time.perf_counter()
        config = ExtractionConfig(updates=args.updates, objective="ddpg", seed=args.seed)
        _, record = extract_actor(
            critic, observations, space["low"], space["high"], config, checkpoint=checkpoint
        )
        out[method] = {
            "curve": curve,
            "wall_time_s": time.perf_counter() - start,
            "updates_per_second": record.updates_per_second,
        }
    return out


def scratch_curves(
    skills: list[TrainedSkill], args: argparse.Namespace
) -> dict[str, dict[str, Any]]:
    from skillbank.skills.sb3 import build_model, make_env
    from skillbank.skills.sb3_weights import actor_from_sb3

    names = list(SPECS)
    prod = product([s.fspa for s in skills], Acceptance.all(2))
    budget = int(args.scratch_factor * args.updates)
    chunk = max(1, budget // args.points)
    out = {}
    for name, cls in (("sac", SACConfig), ("ddpg", DDPGConfig)):
        config = cls(budget=budget, seed=args.seed, **PLATES_SAC)
        env = make_env(args.world, prod, config)
        model = build_model(config, env)
        curve: list[tuple[int, float]] = []
        start = time.perf_counter()
        done = 0
        while done < budget:
            model.learn(total_timesteps=min(chunk, budget - done), reset_num_timesteps=False)
            done = int(model.num_timesteps)
            actor = actor_from_sb3(model, prod.encoding_dim)
            if actor is None:
                raise SystemExit(f"{name} has no actor to evaluate")
            curve.append((done, _success(_policy(skills, names, actor, "max"), args.eval_episodes)))
            print(f"    scratch {name}: {done} steps, success {curve[-1][1]:.2f}", flush=True)
        out[name] = {"curve": curve, "wall_time_s": time.perf_counter() - start}
        env.close()
    return out


def plot(results: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for label, data in results["compose"].items():
        xs, ys = zip(*data["curve"], strict=True)
        ax.plot(xs, ys, marker="o", label=f"composed ({label})")
    for label, data in results["scratch"].items():
        xs, ys = zip(*data["curve"], strict=True)
        ax.plot(xs, ys, marker="s", linestyle="--", label=f"from scratch ({label})")
    ax.set_xlabel("updates")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title("traverse & interrupt on PlatesEE-v0")
    ax.grid(True, linewidth=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", default="skillbank/PlatesEE-v0")
    parser.add_argument("--skill-budget", type=int, default=30_000)
    parser.add_argument("--updates", type=int, default=8_000, help="extraction updates")
    parser.add_argument(
        "--scratch-factor", type=float, default=2.5, help="0: skip the from-scratch runs"
    )
    parser.add_argument("--points", type=int, default=8)
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cache", default="bench/out/skills")
    parser.add_argument(
        "--skills", default=None, help="a folder of <name>.zip skill bundles to use as they are"
    )
    parser.add_argument("--out", default="bench/out")
    parser.add_argument("--only-skill", choices=list(SPECS), help="train one skill and stop")
    args = parser.parse_args()
    if args.only_skill:
        torch.set_num_threads(1)
        learn_skills(args, [args.only_skill])
        return
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print("1. skills")
    skills, skill_times = learn_skills(args)
    print("2. composition (no new exploration)")
    composed = compose_curves(skills, args)
    scratch: dict[str, dict[str, Any]] = {}
    if args.scratch_factor > 0:
        print("3. the conjunction from scratch")
        scratch = scratch_curves(skills, args)
    results = {
        "args": vars(args),
        "skills_wall_time_s": skill_times,
        "compose": composed,
        "scratch": scratch,
    }
    (out / "composition_vs_scratch.json").write_text(json.dumps(results, indent=2))
    plot(results, out / "composition_vs_scratch.png")
    print()
    print(f"{'method':<22} {'updates':>8} {'success':>8} {'wall s':>8}")
    for label, data in composed.items():
        step, rate = data["curve"][-1]
        print(
            f"{'composed (' + label + ')':<22} {step:>8} {rate:>8.2f} {data['wall_time_s']:>8.0f}"
        )
    for label, data in scratch.items():
        step, rate = data["curve"][-1]
        print(f"{'scratch (' + label + ')':<22} {step:>8} {rate:>8.2f} {data['wall_time_s']:>8.0f}")
    print(f"skills: {', '.join(f'{k} {v:.0f} s' for k, v in skill_times.items())}")
    print(f"curve: {out / 'composition_vs_scratch.png'}")


if __name__ == "__main__":
    main()
