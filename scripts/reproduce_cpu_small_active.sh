#!/usr/bin/env bash
# Active vision on cpu-small (results/cpu-small/active/, docs/active.md): data, the learned policy on top of the
# cpu-small-plain scene model (the bundled cpu-small before the randomised look took the name), the thesis's Monte-Carlo Q stream for comparison, the best open-loop plan
# (searched on val), then every policy on 500 occluded test episodes and on a test part of an unseen base seed.
# About 70 minutes on 2 cores: the two trainings run side by side, one thread each (about 55 minutes), the plan
# search and the evaluations take the rest. Runs that exist resume.
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
for part in val:500 test:1000 train:4000; do
    $A generate --out data/cpu-small --split occluded --part "${part%%:*}" --scenes "${part##*:}" --resolution 64 \
        --workers 2 --quiet
done
$A generate --out data/fresh-s7 --split occluded --part test --scenes 1000 --resolution 64 --seed 7 --workers 2 --quiet

train_or_resume() {  # RUN ARGS...
    local run=$1; shift
    if [ -d "$run/checkpoint" ]; then $A train --resume "$run" --quiet; else $A train --out "$run" --quiet "$@"; fi
}
# The learned policy: the view-scoring Q stream, the scene model frozen (configs/cpu-small-active.yaml).
train_or_resume runs/cpu-small-active --config configs/cpu-small-active.yaml train.threads=1 &
learned=$!
# The thesis's Q stream: an MLP over the embedding, Monte-Carlo returns, trained jointly with the scene model.
train_or_resume runs/cpu-small-active-mc --config configs/cpu-small.yaml train.threads=1 train.init_from=cpu-small-plain \
    model.scene_map.view_depth=64 model.q_values=true train.active=true train.updates=500 train.batch_size=16 train.warmup_updates=50 train.lr=0.0003 \
    train.epsilon_decay=0.9995 train.val_every=250 train.checkpoint_every=100 \
    "train.train_data=[data/cpu-small/occluded/train]" "train.val_data=[data/cpu-small/occluded/val]" &
thesis=$!
wait $learned
wait $thesis

$A search-plan runs/cpu-small-active --data data/cpu-small/occluded/val --quiet   # -> runs/cpu-small-active/plan.json
$A evaluate-active runs/cpu-small-active --data data/cpu-small/occluded/test --out results/cpu-small/active --quiet
$A evaluate-active runs/cpu-small-active-mc --data data/cpu-small/occluded/test --policies greedy static+5 \
    --out results/cpu-small/active/thesis-mc --quiet
$A evaluate-active runs/cpu-small-active --data data/fresh-s7/occluded/test --out results/cpu-small/active/fresh-seed \
    --quiet
