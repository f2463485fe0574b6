#!/usr/bin/env bash
# Scan matching for cpu-small-free (docs/results.md, "Off the ring"; results/cpu-small/rigs/val/register/,
# results/cpu-small/rigs/register/): chosen on the free val part and checked on the ring and path ones, written
# into the model (a decision rule: no weight changes), each rig's test part read once, the bundle rebuilt, and the
# bundle scored on the fresh parts of base seed 31. About 90 minutes on 2 cores, most of it evaluation. SOURCE: the
# model to start from (scripts/reproduce_pixel_readout.sh makes it, after scripts/reproduce_rigs.sh, which makes
# the data).
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
SOURCE=${SOURCE:-runs/cpu-small-free-surface}
OUT=results/cpu-small/rigs
mkdir -p $OUT/val/register
$A calibrate "$SOURCE" --rule register --data data/free/occluded/val --max-scenes 200 --quiet \
    > $OUT/val/register/free.md
$A calibrate "$SOURCE" --rule register --data data/cpu-small/occluded/val data/path/occluded/val --max-scenes 100 \
    --quiet --write | tee $OUT/val/register/ring-path.md
for rig in ring free path; do
    $A evaluate "$SOURCE" --data data/${rig/ring/cpu-small}/occluded/test --out $OUT/register/test/$rig --quiet
done
for rig in ring free path; do
    echo "## $rig rig (data/${rig/ring/cpu-small}/occluded/test)"; echo; cat $OUT/register/test/$rig/tables.md; echo
done > $OUT/register/test/tables.md
$A bundle "$SOURCE" --name cpu-small-free --evaluation $OUT/register/test/tables.md --force \
    --command "bash scripts/reproduce_scan_matching.sh"
$A evaluate cpu-small-free --data data/fresh-s31/occluded/test --out $OUT/register/fresh-seed/ring --quiet
for rig in free path; do
    $A evaluate cpu-small-free --data data/fresh-s31-$rig/occluded/test --out $OUT/register/fresh-seed/$rig --quiet
done
