#!/usr/bin/env bash
# What each switch of docs/models.md ("Switches for the thesis's original recipe") is worth
# (results/cpu-small/switches/): the cpu-small preset trained from scratch for a short budget (UPDATES, default 400,
# warm-up 40), once as it is and once with each switch turned (to the thesis's value where it states one), two runs
# at a time on one thread each; then every run paired against its base (the preset's scene_map, or, for
# model.norm, which only the thesis's encoders read, the preset with the cnn_lstm encoder) on the same occluded
# val clips (SCENES, default 300). Val only: these are choices, not tables. About 110 minutes on 2 cores; rerun it
# to resume the training. TRAIN_ONLY=1 stops after the training, EVALUATE_ONLY=1 skips it. Needs data/cpu-small/{clear,occluded}/train and occluded/val
# (scripts/reproduce_cpu_small.sh makes them).
set -euo pipefail
cd "$(dirname "$0")/.."
A=${ACTIVESCENE:-.venv/bin/activescene}
PYTHON=${PYTHON:-.venv/bin/python}
UPDATES=${UPDATES:-400}
SCENES=${SCENES:-300}
RUNS=${RUNS:-runs/switches}
OUT=${OUT:-results/cpu-small/switches}
VAL=data/cpu-small/occluded/val
names=(preset rmsprop constant conv-none raw-queries closest-first lstm lstm-layer-norm position-only)
declare -A switch=(
    [preset]=""
    [rmsprop]="train.optimizer=rmsprop train.lr=1e-5"
    [constant]="train.schedule=constant"
    [conv-none]="model.conv_norm=none"
    [raw-queries]="model.query_frequencies=0"
    [closest-first]="model.matching=closest_first"
    [position-only]="model.match_class_weight=0"
    [lstm]="model.encoder=cnn_lstm"
    [lstm-layer-norm]="model.encoder=cnn_lstm model.norm=layer"
)
base() { case $1 in lstm*) echo lstm ;; *) echo preset ;; esac; }  # the run each is paired against
train() {  # NAME: train one run (the same command again resumes it where it stopped); its log is RUNS/NAME.log
    local name=$1
    # shellcheck disable=SC2086  # the switch is a list of overrides
    $A train --config configs/cpu-small.yaml --out "$RUNS/$name" --quiet train.updates="$UPDATES" \
        train.warmup_updates=40 train.threads=1 "train.val_data=[$VAL]" train.val_every="$UPDATES" \
        train.checkpoint_every=100 ${switch[$name]} >> "$RUNS/$name.log" 2>&1
}
mkdir -p "$RUNS" "$OUT"
[ "${EVALUATE_ONLY:-0}" = 1 ] || for ((i = 0; i < ${#names[@]}; i += 2)); do
    train "${names[i]}" & first=$!
    if ((i + 1 < ${#names[@]})); then
        train "${names[i + 1]}" & second=$!
        wait $second || { wait $first; exit 1; }  # a failed run stops the script before anything is scored
    fi
    wait $first
done
[ "${TRAIN_ONLY:-0}" = 1 ] && exit 0
rows=()
for name in preset rmsprop constant conv-none raw-queries closest-first position-only lstm lstm-layer-norm; do
    if [ "$(base "$name")" = "$name" ]; then  # a base: its own figures
        $A evaluate "$RUNS/$name" --data $VAL --part val --max-scenes "$SCENES" --out "$OUT/$name" --quiet
        rows+=("$name")
    else
        $A evaluate "$RUNS/$name" "$RUNS/$(base "$name")" --paired --data $VAL --max-scenes "$SCENES" \
            --out "$OUT/$name" --quiet
        rows+=("$name:$(base "$name")")
    fi
done
$PYTHON scripts/switches_table.py "$OUT" "${rows[@]}" > "$OUT/switches.md"
cat "$OUT/switches.md"
