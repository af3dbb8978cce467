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
source bench/zoo_train.sh
(train reach_red 30000 --target 0.98; train reach_hand 20000 --target 0.98) &
(train reach_blue 30000 --target 0.98) &
wait
echo "primitives trained into $out"
