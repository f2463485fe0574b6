# cpu-small-yaw: can the map read which way an object faces? cpu-small-plain fine-tuned for 600 updates on the
# occluded rooms with the optional yaw stream beside the thesis's six (docs/world.md "Orientation", docs/models.md):
# the probe before a model of the extended world (duplicates, yaw, more shapes) is trained for it. Chosen and read on val only.
#   activescene generate --out data/cpu-small --split occluded --part train --scenes 4000 --resolution 64 --workers 2
#   activescene generate --out data/cpu-small --split occluded --part val --scenes 500 --resolution 64 --workers 2
#   activescene train --config configs/cpu-small-yaw.yaml --out runs/cpu-small-yaw
# then 1,800 more updates from it:
#   activescene train --config configs/cpu-small-yaw.yaml --out runs/cpu-small-yaw-long \
#       train.init_from=runs/cpu-small-yaw train.updates=1800 train.warmup_updates=0
# and the ablation without the orientation memory (the map alone cannot hold a room-frame yaw):
#   activescene train --config configs/cpu-small-yaw.yaml --out runs/cpu-small-yaw-no-orientation \
#       model.scene_map.orientation=false
# and the pairs from a CNN of their own on the frames:
#   activescene train --config configs/cpu-small-yaw.yaml --out runs/cpu-small-yaw-frames \
#       model.scene_map.orientation_input=frames
# Each is read on val with: activescene evaluate RUN --data data/cpu-small/occluded/val --out results/yaw/val-NAME
extends: cpu-small.yaml
model:
  streams: [class_to_position, position_to_class, pixel_to_class, stacking, neighbour_class, enumerate, yaw]
  scene_map:
    view_depth: 64        # as cpu-small-plain, which it starts from (docs/models.md)
    orientation: true     # an orientation memory beside the map: each cell's mean of the turned yaw pairs
train:
  train_data: [data/cpu-small/occluded/train]
  val_data: [data/cpu-small/occluded/val]
  init_from: cpu-small-plain
  updates: 600
  lr: 0.001
  warmup_updates: 50
  val_every: 300
  checkpoint_every: 150
