"""Build the zoo (``skillbank/zoo``) from trained skill bundles: validate, copy, index.

Run after ``bash bench/train_zoo.sh`` (which writes ``bench/out/zoo/<name>.zip`` and the training
figures ``<name>.json``)::

    .venv/bin/python bench/build_zoo.py [--src bench/out/zoo] [--episodes 200]

or after ``bash bench/train_primitives.sh`` (the reach primitives)::

    .venv/bin/python bench/build_zoo.py --src bench/out/primitives \
        --command "bash bench/train_primitives.sh"

Each bundle's own policy (its actor, run by the downloaded-policy runtime) is validated on
``--episodes`` seeded episodes (seeds 100000 on, none of them seen in training or in the
training evaluation), then the bundle is copied to ``skillbank/zoo/skills/<name>.zip`` and
listed in ``skillbank/zoo/index.json`` with its sha256, size, training record and validation.
Prints the table and the zoo's total size (it must stay under 40 MB).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
from pathlib import Path
from typing import Any

from skillbank.compose.package import skill_policy_bytes
from skillbank.compose.validate import ValidationOptions, validate_policy
from skillbank.skills.bundle import load_bundle
from skillbank.zoo import INDEX, ZOO_DIR

sys.path.insert(0, str(Path(__file__).resolve().parent))
from train_plates import TASKS

ZOO = [n for n in TASKS if n != "joint"]
COMMAND = "bash bench/train_zoo.sh && .venv/bin/python bench/build_zoo.py"
MAX_BYTES = 40 * 1024 * 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--src", default="bench/out/zoo")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument(
        "--command", default=None, help="the command that trained these bundles (each entry's)"
    )
    args = parser.parse_args()
    src = Path(args.src)
    (ZOO_DIR / "skills").mkdir(exist_ok=True)
    entries: list[dict[str, Any]] = []
    for name in ZOO:
        bundle_path = src / f"{name}.zip"
        if not bundle_path.exists():
            print(f"  {name}: no bundle at {bundle_path}, skipped")
            continue
        bundle = load_bundle(bundle_path)
        options = ValidationOptions(episodes=args.episodes, seed=100_000, keep_trajectories=0)
        report = validate_policy(skill_policy_bytes(bundle, 1), options)
        figures_path = src / f"{name}.json"
        figures = json.loads(figures_path.read_text())[0] if figures_path.exists() else {}
        target = ZOO_DIR / "skills" / f"{name}.zip"
        shutil.copyfile(bundle_path, target)
        data = target.read_bytes()
        world_id, spec = TASKS[name]
        entries.append(
            {
                "name": name,
                "world_id": world_id,
                "spec": spec,
                "file": target.name,
                "sha256": hashlib.sha256(data).hexdigest(),
                "size": len(data),
                "training": {
                    **bundle.manifest.training_record,
                    "history": figures.get("history", []),
                    "steps_run": figures.get("steps_run"),
                    **({} if args.command is None else {"command": args.command}),
                },
                "validation": {
                    "episodes": report.episodes,
                    "successes": report.successes,
                    "success_rate": report.success_rate,
                    "interval": [report.ci_low, report.ci_high],
                    "seed": options.seed,
                },
            }
        )
        print(
            f"  {name:20s} {world_id.split('/')[-1]:12s} {report.successes}/{report.episodes} = "
            f"{report.success_rate:.3f} [{report.ci_low:.3f}, {report.ci_high:.3f}]  "
            f"{len(data) / 1e6:.1f} MB",
            flush=True,
        )
    # the entries another script built (the panda world's: bench/train_panda.sh) are kept
    built = {e["name"] for e in entries}
    if INDEX.exists():
        kept = [e for e in json.loads(INDEX.read_text())["entries"] if e["name"] not in built]
        entries = kept + entries
    doc = {"command": COMMAND, "entries": entries}
    INDEX.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    total = sum(e["size"] for e in entries)
    print(
        f"zoo: {len(entries)} skills, {total / 2**20:.1f} MiB (limit {MAX_BYTES / 2**20:.0f} MiB)"
    )
    if total > MAX_BYTES:
        raise SystemExit("the zoo is over its size limit")


if __name__ == "__main__":
    main()
