#!/usr/bin/env bash
# Off the ring and without coloured walls (docs/evaluation.md "Off the ring" and "Without coloured walls";
# results/cpu-small/rigs/, results/cpu-small/walls/). Two fine-tunings of the bundled cpu-small: one that estimates
# its full pose, takes odometry and reads every rig (configs/cpu-small-free.yaml), and one that takes odometry on
# grey walls (configs/cpu-small-uniform-walls-odometry.yaml). Choices on val; the test parts read once. About 100
# minutes on 2 cores: data 10 (beside the cpu-small and uniform suites of scripts/reproduce_sensor_and_walls.sh),
# the two fine-tunings one after the other 65 (two processes on two cores are slower than one after the other),
# the evaluations 25. Runs that exist resume.
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
for rig in free path; do
    for part in val:300 test:1000 train:2000; do
        $A generate --out data/$rig --rig $rig --split occluded --part "${part%%:*}" --scenes "${part##*:}" \
            --resolution 64 --workers 2 --quiet
    done
done

train_or_resume() {  # RUN ARGS...
    local run=$1; shift
    if [ -d "$run/checkpoint" ]; then $A train --resume "$run" --quiet; else $A train --out "$run" --quiet "$@"; fi
}
train_or_resume runs/cpu-small-free --config configs/cpu-small-free.yaml
train_or_resume runs/cpu-small-uniform-walls-odometry --config configs/cpu-small-uniform-walls-odometry.yaml

# Val first (the ring figure decides whether cpu-small-free may replace cpu-small), then test once.
for part in val test; do
    $A evaluate runs/cpu-small-free cpu-small --data data/cpu-small/occluded/$part \
        --out results/cpu-small/rigs/$part/ring --quiet
    for rig in free path; do
        $A evaluate runs/cpu-small-free --data data/$rig/occluded/$part --out results/cpu-small/rigs/$part/$rig --quiet
    done
done
$A evaluate cpu-small runs/cpu-small-uniform-walls runs/cpu-small-uniform-walls-odometry \
    --data data/uniform/occluded/test --out results/cpu-small/walls --quiet
