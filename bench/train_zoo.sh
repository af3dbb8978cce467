#!/usr/bin/env bash
# Trains the zoo's six robot skills (skillbank/zoo/) with one shared reward configuration, in two
# lanes of one CPU thread each. Long: about 95 minutes on a 2-core machine shared with other work.
#
#   bash bench/train_zoo.sh [OUT_DIR]      (default bench/out/zoo; logs in OUT_DIR/*.log)
#
# Every task: SAC 300-200-100, indicator reward, discount 0.95, terminal bonus 10, no step or trap
# penalty; shaping (hop and distance weights 5), counterfactual automaton states, one hindsight
# copy; evaluation on 100 seeded episodes every 5,000 steps, the best evaluated checkpoint kept.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-bench/out/zoo}
mkdir -p "$out"
py=${PYTHON:-.venv/bin/python}
common=(--chunk 5000 --eval-episodes 100 --target 0.95 --no-curriculum --random-automaton-reset
  --terminal-bonus 10 --shaping --shaping-hop-weight 5 --shaping-distance-weight 5
  --counterfactual --hindsight 1
  --learning-rate 1e-3 --tau 0.05 --replay-keep 10000 --seed 0 --save-skills "$out")
train() {  # task budget [more train_plates.py options]
  "$py" bench/train_plates.py --tasks "$1" --budget "$2" "${common[@]}" "${@:3}" \
    --json "$out/$1.json" >"$out/$1.log" 2>&1
}
# traverse_joints needs the most steps (60,000 left it at 0.87 in training, 0.78 validated)
(train traverse 60000; train traverse_joints 100000 --threads 2; train reach_green_joints 30000) &
(train interrupt 50000; train interrupt_joints 60000; train reach_green 30000) &
wait
echo "zoo trained into $out"
