#!/usr/bin/env bash
# The renderer gap (issue: the scene model on Cycles renders of the same rooms; docs/results.md, "Another
# renderer", and docs/experiments.md, "Where the renderer gap is"). Needs the blender extra in .venv-blender:
#   VENV=.venv-blender EXTRAS=dev,blender ACTIVESCENE_SKIP_DEMO=1 bash scripts/setup.sh
# Test: 200 occluded test scenes of the standard seed (the first 200 of cpu-small's test part), drawn by OpenGL
# and by Cycles (16 samples, the backend's defaults), read by cpu-small-plain (the bundled cpu-small before
# the randomised look took the name), paired per scene.
# Val (for choices): 200 val scenes by both, and the probe: the first 40 drawn by Cycles with one difference changed
# at a time.
# About 15 minutes for the test part, 15 for the val part and 3 to 30 for each val variant on 2 cores (128 samples
# with the denoiser are the slowest).
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
B=.venv-blender/bin/activescene
R=results/renderers
mkdir -p "$R" runs/logs
common=(--split occluded --resolution 64 --quiet)

$A generate --out data/renderers/opengl --part test --scenes 200 "${common[@]}"
$B generate --out data/renderers/cycles --part test --scenes 200 --renderer blender --workers 2 "${common[@]}"
$A evaluate cpu-small-plain --data data/renderers/cycles/occluded/test --against data/renderers/opengl/occluded/test \
    --out "$R/test" | tail -12

# Val: 200 scenes drawn by both backends at the defaults, the part the appearance randomisation is chosen on
# (docs/renderers.md, "Appearance").
$A generate --out data/renderers/opengl --part val --scenes 200 "${common[@]}"
$B generate --out data/renderers/cycles --part val --scenes 200 --renderer blender --workers 2 "${common[@]}"
$A evaluate cpu-small-plain --data data/renderers/cycles/occluded/val --against data/renderers/opengl/occluded/val \
    --out "$R/val" > /dev/null
# The probe: the first 40 val scenes drawn by Cycles with one difference changed at a time, each read by
# cpu-small-plain and (once scripts/reproduce_looks.sh has trained it) today's cpu-small against the OpenGL rendering of
# the same scenes; one table per model (results/renderers/probe-MODEL.md).
variant() {  # NAME, then generate's arguments for Cycles
    local name=$1
    shift
    $B generate --out "data/renderers/cycles-$name" --part val --scenes 40 --renderer blender --workers 2 \
        "${common[@]}" "$@"
}
cfg() {  # a DatasetConfig override of the render section: KEY VALUE
    local file="runs/logs/render-$1.json"
    echo "{\"render\": {\"$1\": $2}}" > "$file"
    echo "$file"
}
variant denoised --samples 128 --denoise
variant hard-shadows --config "$(cfg blender_sun_angle_deg 0.0)"
variant no-sky-light --config "$(cfg blender_sky_strength 0.0)"
variant no-bounces --config "$(cfg blender_bounces 0)"
variant anti-aliased --config "$(cfg blender_filter_width 1.5)"
VARIANTS="default denoised hard-shadows no-sky-light no-bounces anti-aliased"
for pair in cpu-small-plain:plain cpu-small:looks; do
    model=${pair%%:*} tag=${pair##*:}
    for name in $VARIANTS; do
        data=data/renderers/cycles-$name/occluded/val
        [ "$name" = default ] && data=data/renderers/cycles/occluded/val
        $A evaluate "$model" --data "$data" --against data/renderers/opengl/occluded/val --max-scenes 40 \
            --out "$R/probe-$tag/val-$name" --quiet > /dev/null
    done
    .venv/bin/python scripts/renderer_probe_table.py $(for n in $VARIANTS; do echo "$R/probe-$tag/val-$n"; done) \
        > "$R/probe-$tag.md"
    cat "$R/probe-$tag.md"
done
