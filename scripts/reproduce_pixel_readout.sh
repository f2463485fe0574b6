#!/usr/bin/env bash
# pixel -> class read at each queried pixel's surface point (docs/experiments.md, section 7; results/cpu-small/pixel/):
# the probe of where the ray read-out loses, then cpu-small-plain, cpu-small-active and cpu-small-free with the current
# view's depth kept in their embedding (model.scene_map.view_depth 64; no training, every other answer unchanged),
# scored on val, once on the test parts (and cpu-small-plain on a test part of an unseen base seed), and bundled in their
# place. About 20 minutes on 2 cores, most of it evaluation. SOURCE, SOURCE_ACTIVE, SOURCE_FREE: the models to start
# from (the runs scripts/reproduce_cpu_small.sh, reproduce_cpu_small_active.sh and reproduce_rigs.sh train, with
# their data).
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
SOURCE=${SOURCE:-runs/cpu-small-scene_map}
SOURCE_ACTIVE=${SOURCE_ACTIVE:-runs/cpu-small-active}
SOURCE_FREE=${SOURCE_FREE:-runs/cpu-small-free}  # scripts/reproduce_rigs.sh, before this script
for split in clear occluded; do
    $A generate --out data/cpu-small --split $split --part test --scenes 1000 --resolution 64 --workers 2 --quiet
done
$A generate --out data/cpu-small --split occluded --part val --scenes 500 --resolution 64 --workers 2 --quiet
$A generate --out data/fresh-s31 --split occluded --part test --scenes 1000 --resolution 64 --seed 31 --workers 2 --quiet
.venv/bin/python scripts/probe_pixel_readout.py "$SOURCE" --data data/cpu-small/occluded/val --scenes 200
.venv/bin/activescene convert "$SOURCE" --view-depth 64 --out runs/cpu-small-surface
.venv/bin/activescene convert "$SOURCE_ACTIVE" --view-depth 64 --out runs/cpu-small-active-surface
.venv/bin/activescene convert "$SOURCE_FREE" --view-depth 64 --out runs/cpu-small-free-surface
$A evaluate runs/cpu-small-surface --data data/cpu-small/occluded/val --part val --quiet --out results/cpu-small/pixel/val
$A evaluate runs/cpu-small-surface --data data/fresh-s31/occluded/test --quiet --out results/cpu-small/pixel/fresh-seed
$A evaluate runs/cpu-small-surface --data data/cpu-small --quiet --out results/cpu-small/pixel/test  # last: RUN/eval
$A bundle runs/cpu-small-surface --name cpu-small-plain --force  # cpu-small until the randomised look took the name
$A bundle runs/cpu-small-active-surface --name cpu-small-active --force \
    --evaluation src/activescene/models/bundled/cpu-small-active/evaluation.md
# cpu-small-free: paired on ring val against the ray read-out, then every rig's test part once.
$A evaluate runs/cpu-small-free-surface "$SOURCE_FREE" --paired --data data/cpu-small/occluded/val --max-scenes 200 \
    --out results/cpu-small/pixel/free-val-ring --quiet
$A evaluate runs/cpu-small-free-surface cpu-small-plain --data data/cpu-small/occluded/test --out results/cpu-small/pixel/rigs/ring \
    --quiet
for rig in free path; do
    $A evaluate runs/cpu-small-free-surface --data data/$rig/occluded/test --out results/cpu-small/pixel/rigs/$rig --quiet
done
for rig in ring free path; do
    echo "## $rig rig (data/${rig/ring/cpu-small}/occluded/test)"; echo; cat results/cpu-small/pixel/rigs/$rig/tables.md; echo
done > results/cpu-small/pixel/rigs/tables.md
$A bundle runs/cpu-small-free-surface --name cpu-small-free --evaluation results/cpu-small/pixel/rigs/tables.md --force
for part in ring:fresh-s31 free:fresh-s31-free path:fresh-s31-path; do  # the fresh-seed parts reproduce_rigs.sh made
    $A evaluate cpu-small-free --data "data/${part##*:}/occluded/test" --out "results/cpu-small/pixel/fresh-seed-free/${part%%:*}" \
        --quiet
done
