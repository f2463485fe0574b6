#!/usr/bin/env bash
# Few-shot streams on the bundled cpu-small model (results/few-shot/): for each task, a new head on the frozen
# embedding (3,000 updates, the thesis's) trained on the first 200 occluded training scenes and scored on the
# first 100 occluded test scenes, beside the same head on a fresh encoder trained from raw frames on the same
# 200 scenes (BASELINE_STEPS updates of 8 clips of 18 frames). About 80 minutes on one core.
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
MODEL=${MODEL:-cpu-small}
for task in ${TASKS:-contains-red count-objects any-stacked contains-cone}; do
    OMP_NUM_THREADS=${THREADS:-1} $A few-shot "$task" --model "$MODEL" --data data/cpu-small \
        --baseline-steps "${BASELINE_STEPS:-1000}" --out results/few-shot
done
cat results/few-shot/*.md | awk 'NR == 1 || NR == 2 || !/^\| task|^\|---/' > results/few-shot/summary.md
