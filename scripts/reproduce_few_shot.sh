#!/usr/bin/env bash
# Few-shot streams on cpu-small-plain (the bundled cpu-small before the randomised look took the name) (results/few-shot/): for each task, a new head on the frozen
# embedding (3,000 updates, the thesis's) trained on the first 200 occluded training scenes and scored on the
# first 100 occluded test scenes, beside the same head on a fresh encoder trained from raw frames on the same
# 200 scenes (BASELINE_STEPS updates of 8 clips of 18 frames, about 15 minutes each on one core); then
# contains-red from 20 scenes (both methods) and 50 (the frozen embedding). First, the choice of head: both
# heads on the frozen embedding, scored on 100 val scenes (results/few-shot/val/). About 100 minutes on one core.
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
MODEL=${MODEL:-cpu-small-plain}
TASKS=${TASKS:-contains-red contains-cone count-objects any-stacked count-stacked}
export OMP_NUM_THREADS=${THREADS:-1}
few_shot() { $A few-shot "$@" --model "$MODEL" --data data/cpu-small; }
for head in slots cells; do
    for task in $TASKS; do few_shot "$task" --head $head --test-part val --out results/few-shot/val/$head; done
done
for task in $TASKS; do
    few_shot "$task" --baseline-steps "${BASELINE_STEPS:-1000}" --out results/few-shot
done
few_shot contains-red --train-scenes 20 --baseline-steps "${BASELINE_STEPS:-1000}" --out results/few-shot/train-20
few_shot contains-red --train-scenes 50 --out results/few-shot/train-50
# Few labels (20 scenes): the head chosen on 200 val scenes (slots against program), then the program head on
# 200 test scenes, read once (results/few-shot/train-20-program/).
for head in slots program; do
    for task in $TASKS; do
        few_shot "$task" --head $head --train-scenes 20 --test-scenes 200 --test-part val --out results/few-shot/val/train-20-$head
    done
done
for task in $TASKS; do
    few_shot "$task" --head program --train-scenes 20 --test-scenes 200 --out results/few-shot/train-20-program
done
one_table() { cat "$@" | awk 'NR == 1 || NR == 2 || !/^\| task|^\|---/'; }  # the tables, one header kept
one_table $(ls results/few-shot/*.md results/few-shot/train-*/*.md | grep -v 'summary.md\|train-20-program.md') \
    > results/few-shot/summary.md  # each task's own files (train-20-program.md is their table again)
for head in slots cells train-20-slots train-20-program; do
    one_table results/few-shot/val/$head/*.md > results/few-shot/val/$head.md
done
one_table results/few-shot/train-20-program/*.md > results/few-shot/train-20-program.md
# The tasks answered from the model's own listed objects, no training (docs/query.md; 100 val scenes, seconds).
.venv/bin/python scripts/tasks_from_answers.py --model "$MODEL" --data data/cpu-small/occluded/val > results/few-shot/val/tasks-from-answers.md
