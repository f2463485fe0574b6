#!/usr/bin/env bash
# The cpu-small results (results/cpu-small/): data, the scene_map model and its memoryless twin, the thesis's
# three encoders with the same recipe, evaluation on the test parts. About 5 hours on 2 cores (the data takes
# 7 minutes); runs that exist resume (delete runs/cpu-small-* to start over).
# Runs train two at a time, one thread each: on 2 cores two one-thread runs together do about 1.4 times the
# work per second of one two-thread run (docs/performance.md). RUNS picks the runs, OUT the results folder,
# PARALLEL how many train at once, SEED the seed (results of other seeds go to OUT/seed-SEED), STOP_AT an
# update to stop at (with a checkpoint; the schedule stays the preset's, so a later run without it goes on).
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
SEED=${SEED:-0}
SUFFIX=$([ "$SEED" = 0 ] && echo "" || echo "-s$SEED")
OUT=${OUT:-results/cpu-small$([ "$SEED" = 0 ] && echo "" || echo "/seed-$SEED")}
$A generate-suite --out data/cpu-small --resolution 64 --train 4000 --val 500 --test 1000 --workers 2 --quiet

train_run() {  # NAME ENCODER [OVERRIDE]
    local name=$1 encoder=$2 extra=${3:-}
    if [ -d runs/cpu-small-$name$SUFFIX/checkpoint ]; then
        $A train --resume runs/cpu-small-$name$SUFFIX --quiet ${STOP_AT:+--stop-at $STOP_AT}
    else
        $A train --config configs/cpu-small.yaml --out runs/cpu-small-$name$SUFFIX --quiet \
            ${STOP_AT:+--stop-at $STOP_AT} model.encoder=$encoder train.threads=1 train.seed=$SEED $extra
    fi
}

# NAME:ENCODER[:OVERRIDE]; scene_map-memoryless clears its map before every frame (model.scene_map.memory=false).
ALL_RUNS="scene_map:scene_map scene_map-memoryless:scene_map:model.scene_map.memory=false cnn_lstm:cnn_lstm cnn:cnn \
    convlstm:convlstm"
runs=() pids=()
for run in ${RUNS:-$ALL_RUNS}; do
    IFS=: read -r name encoder extra <<< "$run"
    runs+=(runs/cpu-small-$name$SUFFIX)
    train_run "$name" "$encoder" "$extra" &
    pids+=($!)
    if [ ${#pids[@]} -ge "${PARALLEL:-2}" ]; then
        for pid in "${pids[@]}"; do wait "$pid"; done  # a failed run stops the script here
        pids=()
    fi
done
for pid in "${pids[@]}"; do wait "$pid"; done
$A evaluate "${runs[@]}" --data data/cpu-small  # each run's scores go to its eval/
# One table of every run of this seed evaluated so far (runs trained a few at a time, RUNS, join it).
evaluated=()
for run in $ALL_RUNS; do
    name=${run%%:*}
    [ -f runs/cpu-small-$name$SUFFIX/eval/metrics.json ] && evaluated+=(runs/cpu-small-$name$SUFFIX)
done
$A evaluate "${evaluated[@]}" --combine --out "$OUT"
if [[ " ${runs[*]} " == *" runs/cpu-small-scene_map$SUFFIX "* && " ${runs[*]} " == *" runs/cpu-small-scene_map-memoryless$SUFFIX "* ]]; then
    $A evaluate runs/cpu-small-scene_map$SUFFIX runs/cpu-small-scene_map-memoryless$SUFFIX --paired \
        --data data/cpu-small/occluded/test --out "$OUT"
fi
