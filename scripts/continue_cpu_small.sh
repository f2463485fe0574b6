#!/usr/bin/env bash
# Twice the cpu-small budget, for cnn and cnn_lstm: 4,000 more updates from the preset's checkpoints
# (runs/cpu-small-{cnn,cnn_lstm} from scripts/reproduce_cpu_small.sh), with a fresh warm-up and cosine
# (a warm restart) and a new clip seed, then the evaluation on both test splits. About 35 minutes on 2 cores.
# Tests whether the cpu-small gap between the encoders is a matter of budget (README, "cpu-small results").
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
for encoder in ${ENCODERS:-cnn_lstm cnn}; do
    out=runs/cpu-small-$encoder-x2
    if [ -f $out/checkpoint/model.safetensors ]; then
        $A train --resume $out --quiet
    else
        $A train --config configs/cpu-small.yaml --out $out --quiet model.encoder=$encoder \
            train.init_from=runs/cpu-small-$encoder train.seed=1
    fi
done
$A evaluate runs/cpu-small-cnn-x2 runs/cpu-small-cnn_lstm-x2 --data data/cpu-small --out results/cpu-small-x2
