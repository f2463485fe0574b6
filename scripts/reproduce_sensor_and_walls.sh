#!/usr/bin/env bash
# What a consumer depth camera's errors and uniform walls cost cpu-small-plain (the bundled cpu-small
# before the randomised look took the name), and what fine-tuning on them
# gives back (docs/results.md "Through a depth camera" and "Without coloured walls"; results/cpu-small/sensor/;
# the walls table comes from scripts/reproduce_rigs.sh). Choices on val; the test parts read once. About 100
# minutes on 2 cores: data 15, the two fine-tunings side by side (one thread each) 40, the third 25, the
# evaluations 20. Runs that exist resume.
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
for split in clear occluded; do
    for part in val:500 test:1000 train:4000; do
        $A generate --out data/cpu-small --split $split --part "${part%%:*}" --scenes "${part##*:}" --resolution 64 \
            --workers 2 --quiet
    done
done
for part in val:500 test:1000 train:4000; do
    $A generate --out data/uniform --split occluded --part "${part%%:*}" --scenes "${part##*:}" --resolution 64 \
        --walls uniform --workers 2 --quiet
done

train_or_resume() {  # RUN ARGS...
    local run=$1; shift
    if [ -d "$run/checkpoint" ]; then $A train --resume "$run" --quiet; else $A train --out "$run" --quiet "$@"; fi
}
train_or_resume runs/cpu-small-noise --config configs/cpu-small-noise.yaml train.threads=1 &
noise=$!
train_or_resume runs/cpu-small-uniform-walls --config configs/cpu-small-uniform-walls.yaml train.threads=1 &
walls=$!
wait $noise
wait $walls
# The same fine-tuning with half the clips left clean (val only, so far: docs/results.md).
train_or_resume runs/cpu-small-noise-mix --config configs/cpu-small-noise.yaml "train.sensor_noise=kinect@0-2,clean_share=0.5"

# Accuracy against noise level: val (for the level range and the look), then test once.
for part in val test; do
    .venv/bin/python scripts/sensor_noise_table.py --models cpu-small-plain runs/cpu-small-noise \
        --data data/cpu-small/occluded/$part --levels 0 0.5 1 2 --out results/cpu-small/sensor/$part
done
.venv/bin/python scripts/sensor_noise_table.py --components --models cpu-small-plain --data data/cpu-small/occluded/val \
    --levels 1 --max-scenes 100 --out results/cpu-small/sensor/val
for part in val test; do  # val first (it was looked at before the test part was read, once)
    .venv/bin/python scripts/sensor_noise_table.py --models runs/cpu-small-noise-mix --data data/cpu-small/occluded/$part \
        --levels 0 0.5 1 2 --out results/cpu-small/sensor/$part-clean-share
done
# The walls table (results/cpu-small/walls/) is written by scripts/reproduce_rigs.sh, which runs after this one and
# adds the fine-tuning with odometry beside cpu-small-plain and runs/cpu-small-uniform-walls.
