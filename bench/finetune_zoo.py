"""Fine-tune zoo skills on their own specs, from their own networks, and re-index them.

Run (long; one CPU thread each)::

    .venv/bin/python bench/finetune_zoo.py --skills traverse,interrupt,interrupt_joints \
        --budget 10000 --every 2000

Each skill goes on training from itself (:func:`skillbank.compose.finetune.finetune` of the
one-skill composition: its automaton is its spec's, so its critics, actor and replay are
copied into the learner rather than fitted, and the actor is held near where it started while
the critics learn; the zoo's own SAC settings and training aids). Every ``--every`` steps the
run evaluates itself (the config's evaluation episodes, seeds 10000 on) and keeps its best model
(the first on ties; the first evaluation is after the behaviour steps); each checkpoint is also
validated on ``--select-episodes`` episodes of seeds 200000 on for the curve, seeds neither the
demo's validation (0-199) nor the zoo's (100000 on) uses. The kept skill is written to ``--out``
with its lineage (fine-tuned from itself), validated on the zoo's 200 seeds and the demo's 200,
and, with ``--install``, copied into ``skillbank/zoo/skills/`` with its index entry updated (the
other entries stay as they are).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import torch

from skillbank.automata.language import fingerprint_of
from skillbank.compose.finetune import WarmStart, finetune
from skillbank.compose.package import skill_policy_bytes
from skillbank.compose.query import parse_query
from skillbank.compose.service import CompositionOptions, Operand
from skillbank.compose.validate import ValidationOptions, validate_policy
from skillbank.skills.bundle import load_bundle, save_bundle
from skillbank.skills.config import SACConfig
from skillbank.skills.skill import TrainedSkill, build_fspa, skill_from_bundle, to_bundle
from skillbank.zoo import INDEX, ZOO_DIR

SELECT_SEED, ZOO_SEED, DEMO_SEED = 200_000, 100_000, 0


def _validate(skill_or_bundle: Any, episodes: int, seed: int) -> dict[str, Any]:
    bundle = skill_or_bundle
    if isinstance(skill_or_bundle, TrainedSkill):
        bundle = to_bundle(skill_or_bundle, "candidate")
    options = ValidationOptions(episodes=episodes, seed=seed, n_envs=25, keep_trajectories=0)
    report = validate_policy(skill_policy_bytes(bundle, 1), options)
    return {
        "episodes": report.episodes,
        "successes": report.successes,
        "success_rate": report.success_rate,
        "interval": [report.ci_low, report.ci_high],
        "seed": seed,
    }


def _text(point: dict[str, Any]) -> str:
    low, high = point["interval"]
    rate = point["success_rate"]
    return f"{point['successes']}/{point['episodes']} = {rate:.3f} [{low:.3f}, {high:.3f}]"


def tune(name: str, args: argparse.Namespace) -> dict[str, Any]:
    """Fine-tune one zoo skill; its figures, the best checkpoint written to ``args.out``."""
    source = ZOO_DIR / "skills" / f"{name}.zip"
    bundle = load_bundle(source, replay_data=True)
    manifest = bundle.manifest
    base = dict(manifest.config)
    overrides = {k: json.loads(v) for k, v in (item.split("=", 1) for item in args.set)}
    config = SACConfig.from_dict({**base, "budget": args.budget, "seed": args.seed, **overrides})
    warm = WarmStart.from_dict(
        {k: json.loads(v) for k, v in (item.split("=", 1) for item in args.warm)}
    )
    checkpoints = list(range(0, args.budget + 1, args.every))
    selection: list[dict[str, Any]] = []
    began = time.perf_counter()

    def judge(steps: int, skill: TrainedSkill) -> None:
        point = _validate(skill, args.select_episodes, SELECT_SEED)
        point.update(steps=steps, wall_s=time.perf_counter() - began)
        selection.append(point)
        print(f"  {name} @ {steps:>6} steps: {_text(point)} (curve seeds)", flush=True)

    query = parse_query(f"{name}@1")
    outcome = finetune(
        [Operand(name, 1, bundle)],
        query,
        CompositionOptions(),
        config,
        warm=warm,
        checkpoints=checkpoints,
        on_checkpoint=judge,
        select_every=args.every,
    )
    # the run's own best evaluated model (its record holds that evaluation)
    skill, steps = outcome.skill, int(outcome.report["kept_steps"])
    lineage = {
        "method": "fine_tune",
        "parents": [{"name": name, "version": 1, "role": "itself", "bundle_sha256": ""}],
        "details": {
            "steps": steps,
            "budget": args.budget,
            "selected_on": {"evaluations": outcome.report["selection"]},
            "command": " ".join(sys.argv),
            "own_networks": outcome.report["own_networks"],
        },
    }
    tuned = to_bundle(dataclasses.replace(skill, lineage=lineage), name, manifest.version_label)
    args.out.mkdir(parents=True, exist_ok=True)
    target = args.out / f"{name}.zip"
    save_bundle(tuned, target)
    zoo = _validate(tuned, 200, ZOO_SEED)
    demo = _validate(tuned, 200, DEMO_SEED)
    before_demo = _validate(bundle, 200, DEMO_SEED)
    print(
        f"{name}: kept {steps} steps; zoo seeds {_text(zoo)}; demo seeds {_text(demo)} "
        f"(before {_text(before_demo)}); {time.perf_counter() - began:.0f} s",
        flush=True,
    )
    return {
        "name": name,
        "kept_steps": steps,
        "selection": selection,
        "validation": zoo,
        "demo_validation": demo,
        "demo_validation_before": before_demo,
        "wall_s": time.perf_counter() - began,
        "file": str(target),
    }


def _own_spec(path: Path, spec_text: str) -> None:
    """Rewrite a bundle whose spec text is not the zoo's (``(F a)`` for ``F a``, as an earlier
    spelling of a one-skill composition's spec had it) with the zoo's text and its automaton,
    after checking that the two mean the same (equal language fingerprints)."""
    skill = skill_from_bundle(load_bundle(path, replay_data=True))
    if skill.spec == spec_text:
        return
    _, _, fspa = build_fspa(skill.world_id, spec_text)
    if fingerprint_of(fspa) != fingerprint_of(skill.fspa):
        raise SystemExit(f"{path}: {skill.spec!r} does not mean {spec_text!r}")
    manifest = load_bundle(path).manifest
    fixed = dataclasses.replace(skill, spec=spec_text, fspa=fspa)
    save_bundle(to_bundle(fixed, manifest.name, manifest.version_label), path)


def install(result: dict[str, Any]) -> None:
    """Copy the fine-tuned bundle into the zoo and update its index entry."""
    doc = json.loads(INDEX.read_text())
    target = ZOO_DIR / "skills" / f"{result['name']}.zip"
    spec_text = next(e["spec"] for e in doc["entries"] if e["name"] == result["name"])
    _own_spec(Path(result["file"]), spec_text)
    shutil.copyfile(result["file"], target)
    data = target.read_bytes()
    bundle = load_bundle(target)
    lineage = bundle.manifest.lineage
    lineage_command = lineage.details.get("command") if lineage is not None else None
    for entry in doc["entries"]:
        if entry["name"] == result["name"]:
            history = entry.get("training", {}).get("history", [])
            entry["sha256"] = hashlib.sha256(data).hexdigest()
            entry["size"] = len(data)
            entry["training"] = {
                **bundle.manifest.training_record,
                "history": history,
                "fine_tune": {
                    "kept_steps": result["kept_steps"],
                    "selection": result["selection"],
                    "demo_validation": result["demo_validation"],
                    "demo_validation_before": result["demo_validation_before"],
                    # the command that fine-tuned it, as its lineage recorded it
                    "command": lineage_command,
                },
            }
            entry["validation"] = result["validation"]
    INDEX.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--skills", required=True, help="zoo skill names, comma separated")
    parser.add_argument("--budget", type=int, default=10_000)
    parser.add_argument("--every", type=int, default=2_000)
    parser.add_argument("--select-episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument(
        "--set", action="append", default=[], help="trainer option KEY=JSON over the skill's own"
    )
    parser.add_argument("--warm", action="append", default=[], help="WarmStart option KEY=JSON")
    parser.add_argument("--out", type=Path, default=Path("bench/out/zoo_finetuned"))
    parser.add_argument("--install", action="store_true", help="into skillbank/zoo")
    parser.add_argument(
        "--install-from",
        type=Path,
        help="install the results of an earlier run (its results.json) and train nothing",
    )
    args = parser.parse_args()
    if args.install_from:
        wanted = set(args.skills.split(","))
        for result in json.loads(args.install_from.read_text()):
            if result["name"] in wanted:
                install(result)
        return
    torch.set_num_threads(args.threads)
    results = [tune(name, args) for name in args.skills.split(",")]
    (args.out / "results.json").write_text(json.dumps(results, indent=1))
    if args.install:
        for result in results:
            install(result)


if __name__ == "__main__":
    main()
