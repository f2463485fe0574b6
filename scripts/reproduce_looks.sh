#!/usr/bin/env bash
# The bundled cpu-small (its run runs/cpu-small-looks): cpu-small-plain fine-tuned on rooms of randomised appearance (render.appearance,
# docs/renderers.md "Appearance"), chosen on the Cycles val part and read once on the test parts
# (docs/results.md, "Another renderer"). Run scripts/renderer_gap.sh first: it makes the Cycles and OpenGL
# renderings of the same val and test scenes this reads. About 5 minutes of data, 20 of training and 40 of
# rendering and evaluation on 2 cores. With VARIANTS=1, then the randomisations measured on the way (the first,
# without reflections, and two tried after it) and the measured option of Cycles scenes in the training data
# (about 2 hours more).
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
R=results/renderers/looks
RUN=${RUN:-runs/cpu-small-looks}
# A runs/cpu-small-looks left from the first randomisation (before render.appearance.reflection) has the same
# training config and would be taken as finished: move it to runs/cpu-small-looks-v1 first.

# Training data: the first 2,000 scenes of each of cpu-small's train parts, each drawn with its own look, and 100
# val scenes each (the training's own val curve).
$A generate-suite --out data/looks --resolution 64 --train 2000 --val 100 --test 0 --appearance randomised \
    --workers 2 --quiet
$A train --config configs/cpu-small-looks.yaml --out "$RUN"

# Val, where the choice is made: the gap on Cycles renders of the val scenes, and the new model against the old
# one on both renderings, paired per scene.
$A evaluate "$RUN" --data data/renderers/cycles/occluded/val --against data/renderers/opengl/occluded/val \
    --out "$R/val-looks" --quiet | tail -12
for look in cycles opengl; do
    $A evaluate "$RUN" cpu-small-plain --paired --data data/renderers/$look/occluded/val \
        --out "$R/val-looks-vs-plain-$look" --quiet | tail -12
done

# Test, read once: the renderer gap on the 200 test scenes, on two fresh base seeds' (7, 53) 100 test scenes drawn
# by both backends, and the OpenGL test parts of cpu-small's evaluation (1,000 scenes of each split).
$A evaluate "$RUN" --data data/renderers/cycles/occluded/test --against data/renderers/opengl/occluded/test \
    --out "$R/test-looks" --quiet | tail -12
common=(--split occluded --resolution 64 --quiet)
for seed in 7 53; do  # 7: also the ring's fresh seed (reproduce_cpu_small_active.sh); 53: used nowhere else
    $A generate --out data/renderers/opengl-seed$seed --part test --scenes 100 --seed $seed "${common[@]}"
    .venv-blender/bin/activescene generate --out data/renderers/cycles-seed$seed --part test --scenes 100 \
        --seed $seed --renderer blender --workers 2 "${common[@]}"
    for model in cpu-small-plain "$RUN"; do
        # cpu-small-plain's beside the gap's own (results/renderers/test-seed*-plain), the new model's with its others
        OUT=$([ "$model" = cpu-small-plain ] && echo results/renderers/test-seed$seed-plain || echo $R/test-seed$seed-looks)
        $A evaluate "$model" --data data/renderers/cycles-seed$seed/occluded/test \
            --against data/renderers/opengl-seed$seed/occluded/test --out "$OUT" --quiet | tail -12
    done
done
$A generate-suite --out data/cpu-small --resolution 64 --train 4000 --val 500 --test 1000 --workers 2 --quiet
$A evaluate "$RUN" --data data/cpu-small --out $R/opengl-test --quiet
$A bundle "$RUN" --name cpu-small --force --evaluation $R/opengl-test/tables.md \
    --command "bash scripts/reproduce_looks.sh"

# What the model still misreads on Cycles val, and how Cycles lights the objects in the OpenGL look's terms
# (val only; docs/experiments.md, section 8; a few minutes).
P=results/renderers/looks-probe
mkdir -p $P
probe=".venv/bin/python scripts/renderer_looks_probe.py"
$probe confusion "$RUN" data/renderers/opengl/occluded/val data/renderers/cycles/occluded/val > $P/confusion-val-looks.md
$probe fit data/renderers/cycles-denoised/occluded/val > $P/fit-cycles-denoised-val.md
$probe fit data/renderers/cycles/occluded/val > $P/fit-cycles-val.md
$probe fit data/renderers/opengl/occluded/val --scenes 20 > $P/fit-opengl-val.md

# The bundled model's other tables beside cpu-small-plain's (docs/query.md, README): its listing threshold chosen
# on occluded val and the test part read with it, and the few-shot tasks on its frozen embedding with the heads
# val chose for cpu-small-plain (200 train scenes and the first 100 test scenes; contains-red from 20 scenes with
# the program head on 200), no fresh-encoder baseline (it does not depend on the model), and the depth camera's
# noise levels on the occluded test part. About 15 minutes.
MODEL=cpu-small OUT=$R/calibrated bash scripts/reproduce_calibrated.sh
for task in contains-red contains-cone count-objects any-stacked count-stacked; do
    $A few-shot $task --model cpu-small --data data/cpu-small --out $R/few-shot --quiet
done
$A few-shot contains-red --model cpu-small --data data/cpu-small --head program --train-scenes 20 --test-scenes 200 \
    --out $R/few-shot/train-20-program --quiet
.venv/bin/python scripts/sensor_noise_table.py --models cpu-small --data data/cpu-small/occluded/test \
    --levels 0 0.5 1 2 --out $R/sensor/test  # through the depth camera (docs/results.md), beside cpu-small-plain's
[ "${VARIANTS:-0}" = 1 ] || exit 0

# The way there (VARIANTS=1), val first and test only for the first randomisation, as measured: the first
# randomisation, without reflections (configs/looks-v1.yaml, the first bundled cpu-small-looks), with the
# same tables as the bundled one's in results/renderers/looks-v1, and the bundled one against it per scene ...
V1=runs/cpu-small-looks-v1
R1=results/renderers/looks-v1
$A generate-suite --out data/looks-v1 --config configs/looks-v1.yaml --resolution 64 --train 2000 --val 100 \
    --test 0 --workers 2 --quiet
$A train --config configs/cpu-small-looks.yaml --out $V1 \
    "train.train_data=[data/looks-v1/clear/train, data/looks-v1/occluded/train]" \
    "train.val_data=[data/looks-v1/clear/val, data/looks-v1/occluded/val]"
for part in val test; do
    $A evaluate $V1 --data data/renderers/cycles/occluded/$part --against data/renderers/opengl/occluded/$part \
        --out $R1/$part-looks --quiet | tail -12
    for look in cycles opengl; do
        $A evaluate "$RUN" $V1 --paired --data data/renderers/$look/occluded/$part --out $R/$part-vs-v1-$look \
            --quiet | tail -12
    done
done
for look in cycles opengl; do
    $A evaluate $V1 cpu-small-plain --paired --data data/renderers/$look/occluded/val --out $R1/val-looks-vs-plain-$look \
        --quiet | tail -12
done
for seed in 7 53; do
    $A evaluate $V1 --data data/renderers/cycles-seed$seed/occluded/test \
        --against data/renderers/opengl-seed$seed/occluded/test --out $R1/test-seed$seed-looks --quiet | tail -12
done
$A evaluate $V1 --data data/cpu-small --out $R1/opengl-test --quiet
$probe confusion $V1 data/renderers/opengl/occluded/val data/renderers/cycles/occluded/val \
    > $P/confusion-val-looks-v1.md
# the probe of scripts/renderer_gap.sh (its Cycles variants of 40 val scenes) read by the first randomisation
PROBED="default denoised hard-shadows no-sky-light no-bounces anti-aliased"
for name in $PROBED; do
    data=data/renderers/cycles-$name/occluded/val
    [ "$name" = default ] && data=data/renderers/cycles/occluded/val
    $A evaluate $V1 --data "$data" --against data/renderers/opengl/occluded/val --max-scenes 40 \
        --out results/renderers/probe-looks-v1/val-$name --quiet > /dev/null
done
.venv/bin/python scripts/renderer_probe_table.py $(for n in $PROBED; do echo results/renderers/probe-looks-v1/val-$n; done) \
    > results/renderers/probe-looks-v1.md

# ... two randomisations aimed at what the probe found in the first one's misreadings, each trained as it was and
# read on the Cycles val part only (about 25 minutes each) ...
parts=(data/renderers/opengl/occluded/val data/looks-v1/occluded/val data/looks/occluded/val)
for name in broad-highlights fitted-light; do
    $A generate-suite --out data/looks-$name --config configs/looks-$name.yaml --resolution 64 --train 2000 \
        --val 100 --test 0 --workers 2 --quiet
    $A train --config configs/cpu-small-looks.yaml --out runs/cpu-small-looks-$name \
        "train.train_data=[data/looks-$name/clear/train, data/looks-$name/occluded/train]" \
        "train.val_data=[data/looks-$name/clear/val, data/looks-$name/occluded/val]"
    $A evaluate runs/cpu-small-looks-$name --data data/renderers/cycles/occluded/val \
        --against data/renderers/opengl/occluded/val --out results/renderers/looks-$name/val-looks --quiet
    $A evaluate runs/cpu-small-looks-$name $V1 --paired --data data/renderers/cycles/occluded/val \
        --out results/renderers/looks-$name/val-vs-looks-cycles --quiet
    parts+=(data/looks-$name/occluded/val)
done
$probe confusion runs/cpu-small-looks-broad-highlights data/renderers/opengl/occluded/val \
    data/renderers/cycles/occluded/val > $P/confusion-val-looks-broad-highlights.md
$probe contrast "${parts[@]}" data/renderers/cycles/occluded/val data/renderers/cycles-denoised/occluded/val \
    > $P/contrast-val.md

# ... and the measured option beside the randomisation: 200 Cycles renders of occluded train scenes in the first
# randomisation's fine-tuning data (configs/cpu-small-looks-cycles.yaml; about 10 minutes of Cycles and 16 of
# training), read on val, then once on the test part, each against that randomisation alone on the same clips
# (not bundled: the issue's fix is the fast renderer's, and this says how much a few Cycles scenes add to it).
L=results/renderers/looks-cycles
.venv-blender/bin/activescene generate --out data/renderers/cycles --part train --scenes 200 --renderer blender \
    --workers 2 "${common[@]}"
$A train --config configs/cpu-small-looks-cycles.yaml --out runs/cpu-small-looks-cycles
for part in val test; do
    $A evaluate runs/cpu-small-looks-cycles --data data/renderers/cycles/occluded/$part \
        --against data/renderers/opengl/occluded/$part --out $L/$part-looks-cycles --quiet | tail -12
    for look in cycles opengl; do
        $A evaluate runs/cpu-small-looks-cycles $V1 --paired --data data/renderers/$look/occluded/$part \
            --out $L/$part-vs-looks-$look --quiet | tail -12
    done
done
