"""Benchmark: the thesis' Figure 6.5 on the plates worlds, composition against from scratch.

Run (long: the from-scratch runs train for as many steps as the traverse skill needed)::

    .venv/bin/python bench/composition_vs_scratch.py --world PlatesEE-v0

1. loads ``traverse`` and ``interrupt`` for the world from ``--skills`` (default the zoo,
   ``skillbank/zoo/skills``; joint-control skills carry the suffix ``_joints``) and reads the
   wall time and steps their training took from their records;
2. composes ``traverse & interrupt`` by ``max`` and by ``average``, with no new exploration:
   the zero-shot policy (``gpi``: 0 updates), then an actor extracted from the frozen composed
   critic, distilled from the zero-shot policy first (``--distill`` updates) and evaluated after
   each of ``--updates`` (default 0, 1K, 5K, 10K, 40K) ascent updates;
3. learns the conjunction from scratch with SAC and with DDPG on the product automaton for as
   many environment steps as the traverse skill needed (``--scratch-steps`` overrides; 0 skips),
   with the same training aids and reward as the skills, evaluated at ``--points`` checkpoints.

Every policy is packaged as a policy bundle and validated by ``skillbank.compose.validate`` on
the same ``--eval-episodes`` seeded episodes (seeds 10000 on). Prints the table (success with its
Wilson interval, wall time of each part, and the ratio of composition's wall time to the
from-scratch run's) and writes the curves as PNG and JSON under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from skillbank.acceptance import Acceptance
from skillbank.automata.product import product
from skillbank.compose.critic import ComposedCritic
from skillbank.compose.extract import ExtractionConfig, extract_actor
from skillbank.compose.gpi import GPIPolicy
from skillbank.compose.package import PolicyComponent, policy_bundle_bytes
from skillbank.compose.validate import ValidationOptions, ValidationReport, validate_policy
from skillbank.runtime.gpi import GPIConfig
from skillbank.skills.actors import Actor
from skillbank.skills.bundle import load_bundle
from skillbank.skills.config import DDPGConfig, SACConfig, config_from_dict
from skillbank.skills.skill import TrainedSkill, skill_from_bundle
from skillbank.zoo import ZOO_DIR

FORMULA = "traverse & interrupt"


def validate(policy: bytes, episodes: int) -> ValidationReport:
    options = ValidationOptions(episodes=episodes, seed=10_000, exact=False, keep_trajectories=0)
    return validate_policy(policy, options)


def figures(report: ValidationReport) -> dict[str, Any]:
    return {
        "success": report.success_rate,
        "ci": [report.ci_low, report.ci_high],
        "successes": report.successes,
        "episodes": report.episodes,
    }


def policy_bytes(
    skills: list[TrainedSkill],
    method: str,
    actor: Actor | None = None,
    gpi: GPIConfig | None = None,
) -> bytes:
    return policy_bundle_bytes(
        formula=FORMULA,
        acceptance=Acceptance.all(len(skills)),
        method=method,
        alpha=1.0,
        world_id=skills[0].world_id,
        action_space=skills[0].action_space,
        components=[
            PolicyComponent(n, 1, s.fspa, s.critic, s.actor)
            for n, s in zip(("traverse", "interrupt"), skills, strict=True)
        ],
        actor=actor,
        gpi=gpi,
    )


def load_skills(args: argparse.Namespace) -> list[TrainedSkill]:
    suffix = "_joints" if args.world == "Plates-v0" else ""
    skills = []
    for name in ("traverse", "interrupt"):
        path = Path(args.skills) / f"{name}{suffix}.zip"
        skill = skill_from_bundle(load_bundle(path))
        r = skill.record
        print(
            f"  {name}{suffix}: {r.budget} steps, {r.wall_time_s:.0f} s, eval {r.eval_success_rate}"
        )
        skills.append(skill)
    return skills


def compose_curves(skills: list[TrainedSkill], args: argparse.Namespace) -> dict[str, Any]:
    prod = product([s.fspa for s in skills], Acceptance.all(2))
    observations = np.concatenate([s.replay.obs for s in skills])
    space = skills[0].action_space
    gpi = GPIConfig()
    out: dict[str, Any] = {}
    for method in ("max", "average"):
        critic = ComposedCritic([s.critic for s in skills], prod, method)
        start = time.perf_counter()
        zero_shot = policy_bytes(skills, method, gpi=gpi)
        compose_wall = time.perf_counter() - start
        report = validate(zero_shot, args.eval_episodes)
        print(f"    {method}: zero-shot {figures(report)}", flush=True)
        teacher = GPIPolicy(critic, [s.actor for s in skills], space["low"], space["high"], gpi)
        points = sorted(set(args.updates))
        curve: list[dict[str, Any]] = []

        def checkpoint(
            step: int, actor: Any, m: str = method, c: list[dict[str, Any]] = curve
        ) -> None:
            rep = validate(policy_bytes(skills, m, actor=actor), args.eval_episodes)
            c.append({"updates": step, **figures(rep)})
            print(f"    {m}: actor after {step} updates {figures(rep)}", flush=True)

        start = time.perf_counter()
        config = ExtractionConfig(updates=max(points), seed=args.seed, distill_updates=args.distill)
        _, record = extract_actor(
            critic,
            observations,
            space["low"],
            space["high"],
            config,
            checkpoint=checkpoint,
            teacher=teacher,
            checkpoint_at=points,
        )
        out[method] = {
            "zero_shot": {
                **figures(report),
                "compose_wall_s": compose_wall,
                "validation_wall_s": report.wall_time_s,
            },
            "actor_curve": curve,
            "actor_wall_time_s": time.perf_counter() - start,
            "distill_wall_time_s": record.distill_wall_time_s,
            "updates_per_second": record.updates_per_second,
        }
    return out


def scratch_curves(skills: list[TrainedSkill], args: argparse.Namespace) -> dict[str, Any]:
    from skillbank.skills.sb3 import build_model, make_env
    from skillbank.skills.sb3_weights import actor_from_sb3

    prod = product([s.fspa for s in skills], Acceptance.all(2))
    steps = args.scratch_steps if args.scratch_steps is not None else skills[0].record.budget
    chunk = max(1, steps // args.points)
    trained = skills[0].config.to_dict()
    trained.pop("algorithm")
    trained["budget"] = steps
    out: dict[str, Any] = {}
    for name, cls in (("sac", SACConfig), ("ddpg", DDPGConfig)):
        known = {k: v for k, v in trained.items() if k in cls.__dataclass_fields__}
        config = config_from_dict({**known, "algorithm": cls.algorithm})
        env = make_env(skills[0].world_id, prod, config)
        model = build_model(config, env)
        curve: list[dict[str, Any]] = []
        start, train_wall = time.perf_counter(), 0.0
        done = 0
        while done < steps:
            t0 = time.perf_counter()
            model.learn(total_timesteps=min(chunk, steps - done), reset_num_timesteps=False)
            train_wall += time.perf_counter() - t0
            done = int(model.num_timesteps)
            actor = actor_from_sb3(model, prod.encoding_dim)
            if actor is None:
                raise SystemExit(f"{name} has no actor to evaluate")
            rep = validate(policy_bytes(skills, "max", actor=actor), args.eval_episodes)
            curve.append({"steps": done, "train_wall_s": train_wall, **figures(rep)})
            print(f"    scratch {name}: {done} steps {figures(rep)}", flush=True)
        out[name] = {
            "curve": curve,
            "wall_time_s": time.perf_counter() - start,
            "train_wall_s": train_wall,
        }
        env.close()
    return out


def plot(results: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for label, data in results["compose"].items():
        xs = [0] + [p["updates"] for p in data["actor_curve"]]
        ys = [data["zero_shot"]["success"]] + [p["success"] for p in data["actor_curve"]]
        left.plot(
            xs[:1],
            ys[:1],
            marker="*",
            markersize=12,
            linestyle="none",
            label=f"zero-shot ({label})",
        )
        left.plot(xs[1:], ys[1:], marker="o", label=f"extracted actor ({label})")
    left.set_xlabel("extraction updates (no environment step)")
    left.set_ylabel("success rate (validated episodes)")
    left.set_title("composition")
    for label, data in results["scratch"].items():
        xs = [p["steps"] for p in data["curve"]]
        ys = [p["success"] for p in data["curve"]]
        right.plot(xs, ys, marker="s", linestyle="--", label=f"from scratch ({label})")
    right.set_xlabel("environment steps (one update each)")
    right.set_title("the conjunction learned from scratch")
    for ax in (left, right):
        ax.set_ylim(-0.02, 1.02)
        ax.grid(True, linewidth=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{FORMULA} on {results['args']['world']}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", default="PlatesEE-v0", choices=["PlatesEE-v0", "Plates-v0"])
    parser.add_argument("--skills", default=str(ZOO_DIR / "skills"))
    parser.add_argument(
        "--updates",
        type=int,
        nargs="+",
        default=[0, 1_000, 6_000, 10_000, 40_000],
        help="extraction updates at which the actor is validated",
    )
    parser.add_argument("--distill", type=int, default=2_000, help="distillation updates first")
    parser.add_argument("--scratch-steps", type=int, default=None, help="0: skip from scratch")
    parser.add_argument("--points", type=int, default=6)
    parser.add_argument("--eval-episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="bench/out")
    parser.add_argument("--skip-compose", action="store_true", help="from scratch only")
    parser.add_argument(
        "--scratch-from", default=None, help="take the from-scratch curves from this JSON result"
    )
    parser.add_argument(
        "--compose-from", default=None, help="take the composition curves from this JSON result"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print("1. skills")
    skills = load_skills(args)
    composed: dict[str, Any] = {}
    if args.compose_from:
        composed = json.loads(Path(args.compose_from).read_text())["compose"]
        print(f"2. composition: from {args.compose_from}")
    elif not args.skip_compose:
        print("2. composition (no new exploration)")
        composed = compose_curves(skills, args)
    scratch: dict[str, Any] = {}
    if args.scratch_from:
        scratch = json.loads(Path(args.scratch_from).read_text())["scratch"]
        print(f"3. the conjunction from scratch: from {args.scratch_from}")
    elif args.scratch_steps != 0:
        print("3. the conjunction from scratch")
        scratch = scratch_curves(skills, args)
    results = {
        "args": vars(args),
        "skills": {
            n: {"steps": s.record.budget, "wall_time_s": s.record.wall_time_s}
            for n, s in zip(("traverse", "interrupt"), skills, strict=True)
        },
        "compose": composed,
        "scratch": scratch,
    }
    stem = f"composition_vs_scratch_{args.world.split('-')[0].lower()}"
    if args.skip_compose:
        stem += "_scratch_only"
    elif args.scratch_steps == 0 and not args.scratch_from:
        stem += "_compose_only"
    (out / f"{stem}.json").write_text(json.dumps(results, indent=2))
    if composed:
        plot(results, out / f"{stem}.png")
    print()
    print(f"{'policy':<34} {'budget':>14} {'success':>8} {'95% CI':>16} {'wall s':>8}")
    for label, data in composed.items():
        z = data["zero_shot"]
        wall = z["compose_wall_s"]
        print(
            f"{'zero-shot (' + label + ')':<34} {'0 updates':>14} {z['success']:>8.3f} "
            f"[{z['ci'][0]:.3f}, {z['ci'][1]:.3f}] {wall:>8.2f}"
        )
        for p in data["actor_curve"]:
            print(
                f"{'extracted actor (' + label + ')':<34} {str(p['updates']) + ' updates':>14} "
                f"{p['success']:>8.3f} [{p['ci'][0]:.3f}, {p['ci'][1]:.3f}]"
            )
        print(
            f"{'':<34} actor extraction wall {data['actor_wall_time_s']:.0f} s "
            f"({data['updates_per_second']:.0f} updates/s)"
        )
    for label, data in scratch.items():
        for p in data["curve"]:
            print(
                f"{'from scratch (' + label + ')':<34} {str(p['steps']) + ' steps':>14} "
                f"{p['success']:>8.3f} [{p['ci'][0]:.3f}, {p['ci'][1]:.3f}] "
                f"{p['train_wall_s']:>8.0f}"
            )
    skill_wall = sum(s.record.wall_time_s for s in skills)
    print(f"skills' own training: {skill_wall:.0f} s in all")


if __name__ == "__main__":
    main()
