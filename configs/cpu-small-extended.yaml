# cpu-small-extended: a scene model of the extended world (docs/world.md "Worlds"): the thesis's five shapes and a
# sphere, a torus and a pyramid (56 classes), a class up to three times in a room (scene.max_per_class 3), and which
# way each object faces (the optional yaw stream with the orientation memory). Fine-tuned from the yaw probe's
# longest run (runs/cpu-small-yaw-long, itself cpu-small-plain with the yaw stream: configs/cpu-small-yaw.yaml);
# the class heads, whose widths grow from 5 to 8 shapes, start fresh. Chosen and read on val only; the test part
# is read once, for docs/results.md.
#   activescene generate --out data/extended --split occluded --part train --scenes 4000 --resolution 64 \
#       --world extended --max-per-class 3 --workers 2
#   activescene generate --out data/extended --split occluded --part val --scenes 500 --resolution 64 \
#       --world extended --max-per-class 3 --workers 2
#   activescene train --config configs/cpu-small-extended.yaml --out runs/cpu-small-extended
# then 1,800 more updates from it (val still rising at 2,400: position -> class 0.922, enumerate 0.844), bundled:
#   activescene train --config configs/cpu-small-extended.yaml --out runs/cpu-small-extended-long \
#       train.init_from=runs/cpu-small-extended train.updates=1800 train.warmup_updates=0
#   activescene evaluate runs/cpu-small-extended-long --data data/extended/occluded/val --out results/extended/val
extends: cpu-small-yaw.yaml
model:
  world: extended
  max_per_class: 3
train:
  train_data: [data/extended/occluded/train]
  val_data: [data/extended/occluded/val]
  init_from: runs/cpu-small-yaw-long
  updates: 2400
  lr: 0.001
  warmup_updates: 50
  val_every: 600
  checkpoint_every: 300
