"""Benchmark: fine-tuning a zoo composition into a skill, against SAC from scratch.

Run (long; one CPU thread each)::

    .venv/bin/python bench/finetune.py --world ee --steps 0,1000,2000,5000,10000 \
        --out bench/out/finetune_ee.json
    .venv/bin/python bench/finetune.py --world joints --steps 0,1000,2000,5000,10000,20000 \
        --out bench/out/finetune_joints.json

For the world's composition of the zoo's ``traverse & interrupt`` (by max; on ``joints`` the
``_joints`` skills) it validates, on the same ``--episodes`` seeded episodes (seeds
``--seed``..), the zero-shot composition, then each arm at each step count of ``--steps``:

* ``finetune``: :func:`skillbank.compose.finetune.finetune` with every warm-start part;
* ``scratch``: the same trainer, spec, settings and training aids (the zoo skills' own config:
  shaping, counterfactual automaton states, hindsight), nothing warm-started;
* with ``--ablations``, also ``actor`` (the distilled actor alone), ``actor+critic`` and
  ``actor+replay``, to tell which part matters.

Every point is a 200-episode validation (the registry's own, ``validate_policy``) with its Wilson
interval; the wall time of each arm's training is printed beside it. ``--png`` draws the curves.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import torch

from skillbank.compose.finetune import WarmStart, composition_spec, finetune
from skillbank.compose.package import skill_policy_bytes
from skillbank.compose.query import parse_query
from skillbank.compose.service import CompositionOptions, Operand, compose
from skillbank.compose.validate import ValidationOptions, validate_policy
from skillbank.skills.bundle import load_bundle, save_bundle
from skillbank.skills.config import SACConfig
from skillbank.skills.skill import TrainedSkill, to_bundle

ZOO = Path(__file__).resolve().parent.parent / "skillbank" / "zoo" / "skills"
WORLDS = {
    "ee": ("traverse", "interrupt"),
    "joints": ("traverse_joints", "interrupt_joints"),
}
ARMS: dict[str, WarmStart] = {
    "finetune": WarmStart(),
    "scratch": WarmStart(actor=False, critic=False, replay=False, behaviour_steps=0),
    "actor": WarmStart(critic=False, replay=False),
    "actor+critic": WarmStart(replay=False),
    "actor+replay": WarmStart(critic=False),
}


def _validate(policy: bytes, episodes: int, seed: int) -> dict[str, Any]:
    options = ValidationOptions(episodes=episodes, seed=seed, n_envs=25, keep_trajectories=0)
    report = validate_policy(policy, options)
    return {
        "successes": report.successes,
        "episodes": report.episodes,
        "success_rate": report.success_rate,
        "interval": [report.ci_low, report.ci_high],
    }


def _line(label: str, point: dict[str, Any]) -> str:
    low, high = point["interval"]
    return (
        f"{label:<28} {point['successes']:>3}/{point['episodes']:<3} "
        f"{point['success_rate']:.3f} [{low:.3f}, {high:.3f}]"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--world", choices=sorted(WORLDS), default="ee")
    parser.add_argument(
        "--skills",
        help="zoo skills to compose by & (default: the world's traverse and interrupt); one "
        "skill fine-tunes that skill on its own spec, from its own networks",
    )
    parser.add_argument("--steps", default="0,1000,2000,5000,10000")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0, help="first validation episode's seed")
    parser.add_argument("--train-seed", type=int, default=0)
    parser.add_argument("--arms", default="finetune,scratch")
    parser.add_argument("--ablations", action="store_true", help="also the warm-start parts")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", help="write every figure here as JSON")
    parser.add_argument("--save-skill", help="write the fine-tuned skill's bundle here")
    parser.add_argument("--png", help="draw the curves into this PNG")
    parser.add_argument("--redraw", help="draw --png from this JSON of an earlier run, run nothing")
    args = parser.parse_args()
    if args.redraw:
        _draw(json.loads(Path(args.redraw).read_text()), Path(args.png))
        return
    torch.set_num_threads(args.threads)
    steps = sorted({int(s) for s in args.steps.split(",")})
    names = tuple(args.skills.split(",")) if args.skills else WORLDS[args.world]
    operands = [
        Operand(name, 1, load_bundle(ZOO / f"{name}.zip", replay_data=True)) for name in names
    ]
    query = parse_query(" & ".join(f"{n}@1" for n in names))
    options = CompositionOptions()
    base = operands[0].bundle.manifest.config
    config = SACConfig.from_dict({**base, "budget": max(steps[-1], 1), "seed": args.train_seed})
    spec = composition_spec(query, {op.label: op.bundle.manifest.spec for op in operands})
    print(f"{args.world}: {' & '.join(names)} = {spec}")
    out: dict[str, Any] = {"world": args.world, "spec": spec, "steps": steps, "arms": {}}
    start = time.perf_counter()
    zero_shot = compose(operands, query, options)
    out["zero_shot"] = _validate(zero_shot.policy_zip, args.episodes, args.seed)
    out["zero_shot"]["compose_s"] = time.perf_counter() - start
    print(_line("zero-shot composition", out["zero_shot"]), flush=True)
    arms = args.arms.split(",") + (
        ["actor", "actor+critic", "actor+replay"] if args.ablations else []
    )
    for arm in arms:
        snapshots: dict[int, TrainedSkill] = {}
        times: dict[int, float] = {}
        began = time.perf_counter()

        def keep(n: int, skill: TrainedSkill) -> None:
            snapshots[n] = skill  # noqa: B023 (used during this arm's run)
            times[n] = time.perf_counter() - began  # noqa: B023 (read during this arm's run)

        # no point before the behaviour steps end stands for a model of fewer steps
        first = min([n for n in steps if n > 0], default=config.budget)
        warm = dataclasses.replace(ARMS[arm], behaviour_steps=min(ARMS[arm].behaviour_steps, first))
        outcome = finetune(
            operands,
            query,
            options,
            config,
            spec_text=spec,
            warm=warm,
            checkpoints=steps,
            on_checkpoint=keep,
        )
        times.setdefault(config.budget, time.perf_counter() - began)
        points = []
        for n in steps:
            bundle = to_bundle(snapshots[n], f"{names[0]}_finetuned")
            point = _validate(skill_policy_bytes(bundle), args.episodes, args.seed)
            point.update(steps=n, train_s=times[n])
            points.append(point)
            print(_line(f"{arm} @ {n} steps ({times[n]:.0f} s)", point), flush=True)
        report = {k: v for k, v in outcome.report.items() if k not in ("state_map",)}
        # the skill the run returns: its best evaluated model (seeds no validation uses)
        kept = _validate(
            skill_policy_bytes(to_bundle(outcome.skill, "kept")), args.episodes, args.seed
        )
        kept["steps"] = outcome.report.get("kept_steps")
        print(_line(f"{arm}: kept ({kept['steps']} steps)", kept), flush=True)
        out["arms"][arm] = {"points": points, "kept": kept, "report": report}
        if arm == "finetune" and args.save_skill:
            skill = dataclasses.replace(outcome.skill)
            save_bundle(to_bundle(skill, f"{'_'.join(names)}_finetuned"), args.save_skill)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(out, indent=2))
    if args.png:
        _draw(out, Path(args.png))


def _draw(out: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    z = out["zero_shot"]
    ax.axhline(z["success_rate"], color="grey", linestyle="--", label="zero-shot composition")
    for arm, data in out["arms"].items():
        report = data.get("report", {})
        rounds = ("composition", "actor")
        acted = sum(report.get(f"behaviour_{w}", {}).get("steps", 0) for w in rounds)
        # a point inside the behaviour steps is the model after them: not drawn
        points = [p for p in data["points"] if p["steps"] == 0 or p["steps"] >= acted]
        xs = [p["steps"] for p in points]
        ys = [p["success_rate"] for p in points]
        lo = [p["interval"][0] for p in points]
        hi = [p["interval"][1] for p in points]
        wall = points[-1]["train_s"]
        label = arm
        if not report.get("actor_fit") and report.get("behaviour_composition"):
            label = f"{arm} (the composition acting its first {acted:,} steps)"
        ax.plot(xs, ys, marker="o", label=f"{label}, {wall / 60:.0f} min")
        ax.fill_between(xs, lo, hi, alpha=0.15)
    ax.set_xlabel("new environment steps")
    ax.set_ylabel(f"validated success ({z['episodes']} seeded episodes)")
    ax.set_ylim(0, 1.02)
    ax.set_title(out["spec"], fontsize=8)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)


if __name__ == "__main__":
    main()
