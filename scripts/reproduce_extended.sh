#!/usr/bin/env bash
# The bundled cpu-small-extended: a scene model of the extended world (eight shapes, a class up to three times, the
# yaw stream with the orientation memory), docs/results.md "The extended world". It starts from the yaw probe's
# longest run, runs/cpu-small-yaw-long (configs/cpu-small-yaw.yaml's commands, about 35 minutes on 2 cores, on
# data/cpu-small's occluded parts): made here first if missing. About 5 minutes of data, 70 of training and 5 of
# calibration and evaluation on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
R=results/extended
W=(--world extended --max-per-class 3 --resolution 64 --workers 2 --quiet)

if [ ! -d runs/cpu-small-yaw-long/checkpoint ]; then
    $A generate --out data/cpu-small --split occluded --part train --scenes 4000 --resolution 64 --workers 2 --quiet
    $A generate --out data/cpu-small --split occluded --part val --scenes 500 --resolution 64 --workers 2 --quiet
    $A train --config configs/cpu-small-yaw.yaml --out runs/cpu-small-yaw --quiet
    $A train --config configs/cpu-small-yaw.yaml --out runs/cpu-small-yaw-long train.init_from=runs/cpu-small-yaw \
        train.updates=1800 train.warmup_updates=0 --quiet
fi
$A generate --out data/extended --split occluded --part train --scenes 4000 "${W[@]}"
$A generate --out data/extended --split occluded --part val --scenes 500 "${W[@]}"
$A train --config configs/cpu-small-extended.yaml --out runs/cpu-small-extended --quiet
$A train --config configs/cpu-small-extended.yaml --out runs/cpu-small-extended-long \
    train.init_from=runs/cpu-small-extended train.updates=1800 train.warmup_updates=0 --quiet
# Chosen on val: the listing threshold (written into the checkpoint), then val's tables and where the shapes are lost.
$A evaluate runs/cpu-small-extended-long --data data/extended/occluded/val --out $R/val --quiet
$A calibrate runs/cpu-small-extended-long --data data/extended/occluded/val --write --out $R/calibrated --quiet
.venv/bin/python scripts/class_breakdown.py runs/cpu-small-extended-long --data data/extended/occluded/val \
    --scenes 300 > $R/val-shapes.md
# Read once: the test part.
$A generate --out data/extended --split occluded --part test --scenes 1000 "${W[@]}"
$A evaluate runs/cpu-small-extended-long --data data/extended/occluded/test --out $R/test --quiet
# And a fresh seed no other file uses, 300 rooms: the figures hold off the standard part.
$A generate --out data/extended-s97 --split occluded --part test --scenes 300 --seed 97 "${W[@]}"
$A evaluate runs/cpu-small-extended-long --data data/extended-s97/occluded/test --out $R/test-seed97 --quiet
echo "bundle it: $A bundle runs/cpu-small-extended-long --name cpu-small-extended --evaluation $R/test/tables.md --force"
