#!/usr/bin/env bash
# Trains the zoo's six robot skills (skillbank/zoo/) with one shared reward configuration, in two
# lanes of one CPU thread each. Long: about 95 minutes on a 2-core machine shared with other work.
#
#   bash bench/train_zoo.sh [OUT_DIR]      (default bench/out/zoo; logs in OUT_DIR/*.log)
#
# Every task: the shared options of bench/zoo_train.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-bench/out/zoo}
mkdir -p "$out"
py=${PYTHON:-.venv/bin/python}
source bench/zoo_train.sh
# traverse_joints needs the most steps (60,000 left it at 0.87 in training, 0.78 validated)
(train traverse 60000; train traverse_joints 100000 --threads 2; train reach_green_joints 30000) &
(train interrupt 50000; train interrupt_joints 60000; train reach_green 30000) &
wait
echo "zoo trained into $out"
