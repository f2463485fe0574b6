#!/usr/bin/env bash
# The cpu-small results (results/cpu-small/): data, three encoders and one ablation, evaluation.
# About 75 minutes on 2 cores, 6 of them for the data (delete runs/cpu-small-* first to start over;
# otherwise runs resume).
# Runs train two at a time, one thread each: on 2 cores two one-thread runs together make about 1.4x
# the updates per second of one two-thread run (README "Speed and size"). cnn and cnn_lstm train for the
# preset's 6,000 updates; convlstm's updates are slower, so it gets 4,300. RUNS picks the runs to train
# and evaluate, OUT the results folder, PARALLEL how many train at once. With both cnn_lstm and cnn among
# the runs, OUT/paired.md holds their paired differences on the occluded test split.
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
$A generate-suite --out data/cpu-small --resolution 64 --train 4000 --test 1000 --workers 2 --quiet

train_run() {  # NAME ENCODER [OVERRIDE]
    local name=$1 encoder=$2 extra=${3:-}
    [ "$encoder" = convlstm ] && extra="$extra train.steps=4300"  # the others keep the preset's steps
    if [ -f runs/cpu-small-$name/checkpoint/model.safetensors ]; then
        $A train --resume runs/cpu-small-$name --quiet
    else
        $A train --config configs/cpu-small.yaml --out runs/cpu-small-$name --quiet model.encoder=$encoder \
            train.threads=1 $extra
    fi
}

# NAME:ENCODER[:OVERRIDE]; cnn_lstm-noskip is the thesis's plain CNN+LSTM, the ablation of recurrent_skip.
runs=() pids=()
for run in ${RUNS:-cnn_lstm:cnn_lstm cnn:cnn convlstm:convlstm cnn_lstm-noskip:cnn_lstm:model.recurrent_skip=false}; do
    IFS=: read -r name encoder extra <<< "$run"
    runs+=(runs/cpu-small-$name)
    train_run "$name" "$encoder" "$extra" &
    pids+=($!)
    if [ ${#pids[@]} -ge "${PARALLEL:-2}" ]; then
        for pid in "${pids[@]}"; do wait "$pid"; done  # a failed run stops the script here
        pids=()
    fi
done
for pid in "${pids[@]}"; do wait "$pid"; done
$A evaluate "${runs[@]}" --data data/cpu-small --out ${OUT:-results/cpu-small}
if [[ " ${runs[*]} " == *" runs/cpu-small-cnn_lstm "* && " ${runs[*]} " == *" runs/cpu-small-cnn "* ]]; then
    .venv/bin/python scripts/paired_difference.py runs/cpu-small-cnn_lstm runs/cpu-small-cnn \
        --data data/cpu-small/occluded/test > ${OUT:-results/cpu-small}/paired.md
fi
