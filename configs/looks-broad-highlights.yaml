# A randomised look tried on the Cycles val part and not kept (docs/experiments.md, section 8, "What the first
# randomisation misread, and three more randomisations"): the first randomisation (configs/looks-v1.yaml) with
# highlights as broad as Cycles' roughness 0.45 (a Phong exponent of about 8) among the narrow ones: shininess
# gains 0.15 to 2 (exponents 5 to 64) instead of 0.5 to 2. A generate --config file; the whole recipe,
# evaluation included, is VARIANTS=1 bash scripts/reproduce_looks.sh (the runs measured were trained from this
# data while it lay at data/looks, so their config.json names that folder):
#   activescene generate-suite --out data/looks-broad-highlights --config configs/looks-broad-highlights.yaml --resolution 64 \
#       --train 2000 --val 100 --test 0 --workers 2
#   activescene train --config configs/cpu-small-looks.yaml --out runs/cpu-small-looks-broad-highlights \
#       'train.train_data=[data/looks-broad-highlights/clear/train, data/looks-broad-highlights/occluded/train]' \
#       'train.val_data=[data/looks-broad-highlights/clear/val, data/looks-broad-highlights/occluded/val]'
render:
  appearance:
    sun: [0.8, 1.3]
    sun_tint: 0.1
    ambient: [0.6, 1.4]
    sky: [0.0, 0.6]
    bounce: [0.0, 0.3]
    shadow_blur: [1.0, 4.0]
    specular: [0.0, 1.5]
    shininess: [0.15, 2.0]
    exposure: [0.8, 1.3]
    gamma: [0.85, 1.15]
    albedo: 0.1
    pixel_noise: [0.0, 12.0]
