#!/usr/bin/env bash
# Trains the zoo's panda-gym skills (world panda/Reach-v3, `pip install skillbank[panda]`) with
# `skillbank train`, in two lanes of one CPU thread each, then validates each bundle's own policy
# on 200 seeded episodes (seeds 100000 on, as bench/build_zoo.py does), copies it into
# skillbank/zoo/skills/ and writes its entry in skillbank/zoo/index.json (the panda entries
# only; the others are left as they are), the exact training command beside it.
#
#   bash bench/train_panda.sh [OUT_DIR]     (default bench/out/panda; logs in OUT_DIR/*.log)
#   INDEX_ONLY=1 bash bench/train_panda.sh  (validate and index the bundles already in OUT_DIR)
#
# panda-gym starts every episode from one arm posture, so the seeded validation rolls out one
# start 200 times; each entry also records the success from 200 random end-effector starts
# (skillbank.demo.panda.random_start_report), which is what tells the skills apart.
#
# Every skill: SAC 300-200-100 with the zoo's shared reward (indicator, discount 0.95, terminal
# bonus 10, no step or trap penalty), shaping (hop and distance weights 5), counterfactual
# automaton states, random automaton resets, and the reverse curriculum through the world's
# reset (skillbank.sim.panda:start_near): 80% of the training episodes start within a radius of
# a target that makes progress, widening from 0.1 to 0.5 m, so each critic knows the whole
# workspace, not only the path from panda-gym's one start (what zero-shot composition needs).
# No hindsight: the targets are constants, not goal fields.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-bench/out/panda}
mkdir -p "$out"
py=${PYTHON:-.venv/bin/python}
skillbank=${SKILLBANK:-.venv/bin/skillbank}
common='"horizon": 50, "eval_episodes": 20, "learning_starts": 500, "learning_rate": 0.001,
 "tau": 0.05, "terminal_bonus": 10.0, "shaping": true, "shaping_hop_weight": 5.0,
 "shaping_distance_weight": 5.0, "counterfactual": true, "random_automaton_reset": true,
 "curriculum": true, "curriculum_fraction": 0.5, "curriculum_probability": 0.8,
 "replay_keep": 10000, "seed": 0'
common=$(echo "$common" | tr -d '\n')

train() {  # name budget spec
  local config="{\"budget\": $2, $common}"
  local command="OMP_NUM_THREADS=1 skillbank train panda '$3' --name $1 --algorithm sac"
  command+=" --config '$config' -o $1.zip"
  echo "$command" >"$out/$1.command"
  local start=$SECONDS
  OMP_NUM_THREADS=1 "$skillbank" train panda "$3" --name "$1" --algorithm sac \
    --config "$config" -o "$out/$1.zip" --json >"$out/$1.log" 2>&1
  echo "  $1: trained in $((SECONDS - start)) s"
}

if [ -z "${INDEX_ONLY:-}" ]; then
  (train panda_reach_a 8000 "F near_a"; train panda_reach_b 8000 "F near_b") &
  (train panda_reach_c 8000 "F near_c"; train panda_a_then_b 16000 "F(near_a & F near_b)") &
  wait
fi

# pybullet writes its start-up arguments to stdout, once per env: left out here
OUT="$out" OMP_NUM_THREADS=1 "$py" - <<'EOF' | grep -v -e '^argv\[' -e '^pybullet build'
import hashlib, json, os, shutil
from pathlib import Path

from skillbank.compose.package import skill_policy_bytes
from skillbank.compose.validate import ValidationOptions, validate_policy
from skillbank.demo.panda import close_envs, random_start_report
from skillbank.skills.bundle import load_bundle
from skillbank.zoo import INDEX, ZOO_DIR

out = Path(os.environ["OUT"])
names = ["panda_reach_a", "panda_reach_b", "panda_reach_c", "panda_a_then_b"]
doc = json.loads(INDEX.read_text())
entries = [e for e in doc["entries"] if e["name"] not in names]
for name in names:
    bundle = load_bundle(out / f"{name}.zip")
    options = ValidationOptions(episodes=200, seed=100_000, keep_trajectories=0)
    policy = skill_policy_bytes(bundle, 1)
    report = validate_policy(policy, options)
    wide = random_start_report(policy, 200)
    target = ZOO_DIR / "skills" / f"{name}.zip"
    shutil.copyfile(out / f"{name}.zip", target)
    data = target.read_bytes()
    manifest = bundle.manifest
    entries.append({
        "name": name,
        "world_id": manifest.world_id,
        "spec": manifest.spec,
        "file": target.name,
        "sha256": hashlib.sha256(data).hexdigest(),
        "size": len(data),
        "training": {
            **{k: v for k, v in manifest.training_record.items() if k != "return_curve"},
            "command": (out / f"{name}.command").read_text().strip(),
            "steps_run": manifest.training_record["budget"],
        },
        "validation": {
            "episodes": report.episodes,
            "successes": report.successes,
            "success_rate": report.success_rate,
            "interval": [report.ci_low, report.ci_high],
            "seed": options.seed,
            "random_starts": {
                "episodes": wide["episodes"],
                "successes": wide["successes"],
                "success_rate": wide["success_rate"],
                "interval": [wide["ci_low"], wide["ci_high"]],
                "seed": 0,
            },
        },
    })
    print(f"  {name:16s} {report.successes}/{report.episodes} = {report.success_rate:.3f} "
          f"[{report.ci_low:.3f}, {report.ci_high:.3f}]; from random starts "
          f"{wide['successes']}/{wide['episodes']} [{wide['ci_low']:.3f}, {wide['ci_high']:.3f}]"
          f"  {len(data) / 1e6:.1f} MB", flush=True)
close_envs()
doc["entries"] = entries
INDEX.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
total = sum(e["size"] for e in entries)
print(f"zoo: {len(entries)} skills, {total / 2**20:.1f} MiB")
EOF
