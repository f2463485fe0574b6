# The first randomised look (docs/experiments.md, section 8): the bundled randomisation (render/appearance.py
# RANDOMISED) without the surroundings' reflection (render.appearance.reflection), which the first
# cpu-small-looks was fine-tuned with, and the looks the two randomisations tried after it (looks-*.yaml)
# were measured against. A generate --config file; with VARIANTS=1, scripts/reproduce_looks.sh makes its data
# and model (runs/cpu-small-looks-v1, trained while this data lay at data/looks, so its config.json names that
# folder):
#   activescene generate-suite --out data/looks-v1 --config configs/looks-v1.yaml --resolution 64 \
#       --train 2000 --val 100 --test 0 --workers 2
#   activescene train --config configs/cpu-small-looks.yaml --out runs/cpu-small-looks-v1 \
#       'train.train_data=[data/looks-v1/clear/train, data/looks-v1/occluded/train]' \
#       'train.val_data=[data/looks-v1/clear/val, data/looks-v1/occluded/val]'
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
