#!/usr/bin/env bash
# pixel -> class read at each queried pixel's surface point (docs/experiments.md, section 7; results/cpu-small/pixel/):
# the probe of where the ray read-out loses, then cpu-small and cpu-small-active with the current view's depth kept in
# their embedding (model.scene_map.view_depth 64; no training, every other answer unchanged), scored on the occluded
# val part, once on the test parts and on a test part of an unseen base seed, and bundled in their place.
# About 10 minutes on 2 cores, most of it data. SOURCE and SOURCE_ACTIVE: the models to start from (default: the
# runs scripts/reproduce_cpu_small.sh and reproduce_cpu_small_active.sh train).
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
SOURCE=${SOURCE:-runs/cpu-small-scene_map}
SOURCE_ACTIVE=${SOURCE_ACTIVE:-runs/cpu-small-active}
for split in clear occluded; do
    $A generate --out data/cpu-small --split $split --part test --scenes 1000 --resolution 64 --workers 2 --quiet
done
$A generate --out data/cpu-small --split occluded --part val --scenes 500 --resolution 64 --workers 2 --quiet
$A generate --out data/fresh-s31 --split occluded --part test --scenes 1000 --resolution 64 --seed 31 --workers 2 --quiet
.venv/bin/python scripts/probe_pixel_readout.py "$SOURCE" --data data/cpu-small/occluded/val --scenes 200
.venv/bin/python scripts/with_view_depth.py "$SOURCE" --view-depth 64 --out runs/cpu-small-surface
.venv/bin/python scripts/with_view_depth.py "$SOURCE_ACTIVE" --view-depth 64 --out runs/cpu-small-active-surface
$A evaluate runs/cpu-small-surface --data data/cpu-small/occluded/val --part val --quiet --out results/cpu-small/pixel/val
$A evaluate runs/cpu-small-surface --data data/fresh-s31/occluded/test --quiet --out results/cpu-small/pixel/fresh-seed
$A evaluate runs/cpu-small-surface --data data/cpu-small --quiet --out results/cpu-small/pixel/test  # last: RUN/eval
$A bundle runs/cpu-small-surface --name cpu-small --force
$A bundle runs/cpu-small-active-surface --name cpu-small-active --force \
    --evaluation src/activescene/models/bundled/cpu-small-active/evaluation.md
