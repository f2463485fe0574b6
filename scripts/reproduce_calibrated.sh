#!/usr/bin/env bash
# The bundled cpu-small with its listing threshold chosen on occluded val (activescene calibrate), scored on the
# occluded test part once (results/cpu-small/calibrated/). The bundle itself keeps the thesis's 0.5, the
# threshold every other table in results/ was measured with. About 4 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
rm -rf runs/cpu-small-calibrated
mkdir -p results/cpu-small/calibrated
cp -r src/activescene/models/bundled/cpu-small runs/cpu-small-calibrated
$A calibrate runs/cpu-small-calibrated --data data/cpu-small/occluded/val --write --quiet | tee results/cpu-small/calibrated/calibrate.md
$A evaluate runs/cpu-small-calibrated --data data/cpu-small/occluded/test --out results/cpu-small/calibrated --quiet
