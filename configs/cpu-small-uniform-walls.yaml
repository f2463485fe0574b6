# cpu-small-uniform-walls: what the coloured walls are worth (the thesis's open question, docs/world.md). The
# cpu-small-plain model fine-tuned for 1,000 updates on occluded rooms whose four walls are one grey (scene.walls:
# uniform), so nothing in a frame tells which way the camera faces but the objects and the obstacle; no odometry.
# Needs data/uniform/occluded/{train,val}:
#   activescene generate --out data/uniform --split occluded --part train --scenes 4000 --resolution 64 --walls uniform
extends: cpu-small.yaml
model:
  scene_map:
    view_depth: 64        # as cpu-small-plain, which it starts from: pixels read at their surface (docs/models.md)
train:
  train_data: [data/uniform/occluded/train]
  val_data: [data/uniform/occluded/val]
  init_from: cpu-small-plain
  updates: 1000
  lr: 0.001
  warmup_updates: 50
  val_every: 500
  checkpoint_every: 250
