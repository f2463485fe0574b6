#!/usr/bin/env bash
# Off the ring and without coloured walls (docs/results.md "Off the ring" and "Without coloured walls";
# results/cpu-small/rigs/, results/cpu-small/walls/). Two fine-tunings of cpu-small-plain: one that estimates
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

# Decision rules on val, as for every model (docs/world.md "Odometry", docs/query.md): how far the pose head is
# trusted against the odometry (pure dead reckoning or a Kalman filter), then the listing threshold.
RIG_VAL="data/cpu-small/occluded/val data/free/occluded/val data/path/occluded/val"
$A calibrate runs/cpu-small-free --rule pose-sigma --data $RIG_VAL --out results/cpu-small/rigs/val/pose-sigma \
    --write --quiet
$A calibrate runs/cpu-small-free --data $RIG_VAL --max-scenes 300 --quiet --write
$A calibrate runs/cpu-small-uniform-walls-odometry --rule pose-sigma --data data/uniform/occluded/val \
    --out results/cpu-small/walls/val-pose-sigma --quiet

# The test parts, once.
$A evaluate runs/cpu-small-free cpu-small-plain --data data/cpu-small/occluded/test --out results/cpu-small/rigs/test/ring \
    --quiet
for rig in free path; do
    $A evaluate runs/cpu-small-free --data data/$rig/occluded/test --out results/cpu-small/rigs/test/$rig --quiet
done
$A evaluate cpu-small-plain runs/cpu-small-uniform-walls runs/cpu-small-uniform-walls-odometry \
    --data data/uniform/occluded/test --out results/cpu-small/walls --quiet
# One file of the three rigs' tables, shipped beside the bundled model.
for rig in ring free path; do
    echo "## $rig rig (data/${rig/ring/cpu-small}/occluded/test)"; echo; cat results/cpu-small/rigs/test/$rig/tables.md; echo
done > results/cpu-small/rigs/test/tables.md
$A bundle runs/cpu-small-free --name cpu-small-free --evaluation results/cpu-small/rigs/test/tables.md --force \
    --command "bash scripts/reproduce_rigs.sh"
# The bundle on scenes of a base seed no other file uses (31): a fresh test part per rig.
A_FRESH="--seed 31 --resolution 64 --split occluded --part test --scenes 1000 --workers 2 --quiet"
$A generate --out data/fresh-s31 $A_FRESH
for rig in free path; do $A generate --out data/fresh-s31-$rig --rig $rig $A_FRESH; done
$A evaluate cpu-small-free --data data/fresh-s31/occluded/test --out results/cpu-small/rigs/fresh-seed/ring --quiet
for rig in free path; do
    $A evaluate cpu-small-free --data data/fresh-s31-$rig/occluded/test --out results/cpu-small/rigs/fresh-seed/$rig \
        --quiet
done
