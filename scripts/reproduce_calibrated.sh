#!/usr/bin/env bash
# MODEL (default cpu-small-plain, the bundled cpu-small before the randomised look took the name) with its listing threshold chosen on occluded val (activescene calibrate), scored on the
# occluded test part once (OUT, default results/cpu-small/calibrated/; MODEL=cpu-small OUT=results/renderers/looks/calibrated
# for today's cpu-small). cpu-small and cpu-small-plain keep the thesis's 0.5, the threshold their other tables in results/ were measured with. About 4 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
MODEL=${MODEL:-cpu-small-plain}
OUT=${OUT:-results/cpu-small/calibrated}
rm -rf runs/cpu-small-calibrated
mkdir -p "$OUT" runs
cp -r "src/activescene/models/bundled/$MODEL" runs/cpu-small-calibrated
$A calibrate runs/cpu-small-calibrated --data data/cpu-small/occluded/val --write --quiet | tee "$OUT/calibrate.md"
$A evaluate runs/cpu-small-calibrated --data data/cpu-small/occluded/test --out "$OUT" --quiet
