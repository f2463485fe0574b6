#!/usr/bin/env bash
# Active vision on the cpu-small preset (results/cpu-small/active/): after scripts/reproduce_cpu_small.sh.
# The supervised scene_map run is trained on jointly with a new Q stream (docs/active.md) for 500 updates of
# 16 episodes; exploration decays by 0.9995 per episode (the thesis's 0.9999 would stay near 0.45 within this
# budget). Then 500 test episodes of 14 frames for every policy. About 30 minutes on one thread beside other
# work (26 to train, 4 to evaluate).
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
RUN=runs/cpu-small-active
if [ -d $RUN/checkpoint ]; then
    $A train --resume $RUN --quiet
else
    $A train --config configs/cpu-small.yaml --out $RUN --quiet train.init_from=runs/cpu-small-scene_map \
        model.q_values=true train.active=true train.steps=500 train.batch_size=16 train.warmup_steps=50 \
        train.lr=0.0003 train.epsilon_decay=0.9995 train.val_every=250 train.checkpoint_every=200
fi
$A evaluate-active $RUN --data data/cpu-small/occluded/test --episodes 500 --out results/cpu-small/active
