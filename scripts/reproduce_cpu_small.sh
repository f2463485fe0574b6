#!/usr/bin/env bash
# The cpu-small results (results/cpu-small/): data, three encoders, evaluation. About 65 minutes on 2 cores.
# cnn and cnn_lstm train for the preset's 4,000 updates (about 20 minutes each); convlstm's updates are
# slower, so it gets 2,500 (about 16 minutes) to stay within the same time budget.
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
$A generate-suite --out data/cpu-small --resolution 64 --train 4000 --test 1000 --workers 2 --quiet
for encoder in ${ENCODERS:-cnn_lstm cnn convlstm}; do
    steps=4000
    [ "$encoder" = convlstm ] && steps=2500
    if [ -f runs/cpu-small-$encoder/checkpoint/model.safetensors ]; then
        $A train --resume runs/cpu-small-$encoder --quiet
    else
        $A train --config configs/cpu-small.yaml --out runs/cpu-small-$encoder --quiet model.encoder=$encoder \
            train.steps=$steps
    fi
done
$A evaluate runs/cpu-small-cnn runs/cpu-small-cnn_lstm runs/cpu-small-convlstm --data data/cpu-small \
    --out results/cpu-small
