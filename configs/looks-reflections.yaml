# A randomised look tried on the Cycles val part (docs/experiments.md, section 8): the bundled randomisation
# (render/appearance.py RANDOMISED) and the surroundings' reflection, a Fresnel term that Cycles' Principled
# BSDF has and the OpenGL look had not (render.appearance.reflection): top faces seen from the side take the
# sky's colour, the floor the sky's. `scripts/renderer_looks_probe.py fit` puts Cycles' at a gain of about
# 0.2 (median; 90th percentile 0.43, denoised val renders); the range covers 0 to 1. Data and training as in
# looks-broad-highlights.yaml, with data/looks-reflections:
#   activescene generate-suite --out data/looks-reflections --config configs/looks-reflections.yaml --resolution 64 \
#       --train 2000 --val 100 --test 0 --workers 2
#   activescene train --config configs/cpu-small-looks.yaml --out runs/cpu-small-looks-reflections \
#       'train.train_data=[data/looks-reflections/clear/train, data/looks-reflections/occluded/train]' \
#       'train.val_data=[data/looks-reflections/clear/val, data/looks-reflections/occluded/val]'
render:
  appearance:
    sun: [0.8, 1.3]
    sun_tint: 0.1
    ambient: [0.6, 1.4]
    sky: [0.0, 0.6]
    bounce: [0.0, 0.3]
    shadow_blur: [1.0, 4.0]
    specular: [0.0, 1.5]
    shininess: [0.5, 2.0]
    exposure: [0.8, 1.3]
    gamma: [0.85, 1.15]
    albedo: 0.1
    pixel_noise: [0.0, 12.0]
    reflection: [0.0, 1.0]
