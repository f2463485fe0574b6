#!/usr/bin/env bash
# The cpu-small results (results/cpu-small/): data, three encoders and one ablation, evaluation.
# About 85 minutes on 2 cores, 6 of them for the data (delete runs/cpu-small-* first to start over;
# otherwise runs resume).
# cnn and cnn_lstm train for the preset's 5,000 updates (about 18 minutes each); convlstm's updates are
# slower, so it gets 3,600 to stay within the same time budget. RUNS picks the runs to train and
# evaluate, OUT the results folder.
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
$A generate-suite --out data/cpu-small --resolution 64 --train 4000 --test 1000 --workers 2 --quiet
# NAME:ENCODER[:OVERRIDE]; cnn_lstm-noskip is the thesis's plain CNN+LSTM, the ablation of recurrent_skip.
runs=()
for run in ${RUNS:-cnn_lstm:cnn_lstm cnn:cnn convlstm:convlstm cnn_lstm-noskip:cnn_lstm:model.recurrent_skip=false}; do
    IFS=: read -r name encoder extra <<< "$run"
    runs+=(runs/cpu-small-$name)
    steps=5000
    [ "$encoder" = convlstm ] && steps=3600
    if [ -f runs/cpu-small-$name/checkpoint/model.safetensors ]; then
        $A train --resume runs/cpu-small-$name --quiet
    else
        $A train --config configs/cpu-small.yaml --out runs/cpu-small-$name --quiet model.encoder=$encoder \
            train.steps=$steps $extra
    fi
done
$A evaluate "${runs[@]}" --data data/cpu-small --out ${OUT:-results/cpu-small}
