#!/usr/bin/env bash
# Trains the zoo's reach primitives on PlatesEE-v0 (F psi_r, F psi_b, F psi_h; F psi_g is
# reach_green from bench/train_zoo.sh) with the zoo's shared reward configuration, two lanes.
#
#   bash bench/train_primitives.sh [OUT_DIR]   (default bench/out/primitives; logs in OUT_DIR)
#
# The hand is in sight in only part of the episodes (it enters at a step drawn from 10-150 of
# 100, or never), so F psi_h has a ceiling well below 1 by the world's construction.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-bench/out/primitives}
mkdir -p "$out"
py=${PYTHON:-.venv/bin/python}
common=(--chunk 5000 --eval-episodes 100 --target 0.98 --no-curriculum --random-automaton-reset
  --terminal-bonus 10 --shaping --shaping-hop-weight 5 --shaping-distance-weight 5
  --counterfactual --hindsight 1
  --learning-rate 1e-3 --tau 0.05 --replay-keep 10000 --seed 0 --save-skills "$out")
train() {  # task budget [more train_plates.py options]
  "$py" bench/train_plates.py --tasks "$1" --budget "$2" "${common[@]}" "${@:3}" \
    --json "$out/$1.json" >"$out/$1.log" 2>&1
}
(train reach_red 30000; train reach_hand 20000) &
(train reach_blue 30000) &
wait
echo "primitives trained into $out"
