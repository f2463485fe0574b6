#!/usr/bin/env bash
# The cpu-small results (results/cpu-small/): data, three encoders, evaluation. About 70 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
$A generate-suite --out data/cpu-small --resolution 64 --train 4000 --test 1000 --workers 2 --quiet
for encoder in ${ENCODERS:-cnn_lstm cnn convlstm}; do
    [ -f runs/cpu-small-$encoder/checkpoint/model.safetensors ] && resume="--resume runs/cpu-small-$encoder" || resume=""
    if [ -n "$resume" ]; then
        $A train $resume --quiet
    else
        $A train --config configs/cpu-small.yaml --out runs/cpu-small-$encoder --quiet model.encoder=$encoder
    fi
done
$A evaluate runs/cpu-small-cnn runs/cpu-small-cnn_lstm runs/cpu-small-convlstm --data data/cpu-small \
    --out results/cpu-small
