# The first cpu-small-looks (configs/looks-v1.yaml) with Cycles images in its training data: the same
# fine-tuning (1,000 updates from cpu-small-plain on the first randomisation's looks) with 200 Cycles renders of
# occluded train scenes beside the 4,000 randomised ones (clips drawn uniformly over the scenes, so about 1 in 21
# is a Cycles clip). The measured option beside the randomisation (docs/results.md, "Another renderer"): how
# much do a few Cycles scenes buy? (runs/cpu-small-looks-cycles was trained while the first randomisation's data
# lay at data/looks, so its config.json names that folder.) Its Cycles data:
#   .venv-blender/bin/activescene generate --out data/renderers/cycles --part train --scenes 200 \
#       --renderer blender --workers 2 --split occluded --resolution 64
extends: cpu-small-looks.yaml
train:
  train_data: [data/looks-v1/clear/train, data/looks-v1/occluded/train, data/renderers/cycles/occluded/train]
  val_data: [data/looks-v1/clear/val, data/looks-v1/occluded/val]
