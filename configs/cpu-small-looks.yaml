# cpu-small-looks, bundled as cpu-small (the default model): cpu-small-plain fine-tuned for 1,000 updates on
# rooms of randomised appearance (every scene its own sun, ambient, sky and floor light, shadow softness,
# highlight, reflection of the sky and the floor, exposure, gamma, albedo and pixel noise; render.appearance,
# docs/renderers.md "Appearance"), so that it reads Cycles renders of its rooms as well as its own renderer's
# (docs/results.md, "Another renderer"). Same scenes as cpu-small's data, other looks:
#   activescene generate-suite --out data/looks --resolution 64 --train 2000 --val 100 --test 0 --appearance randomised --workers 2
extends: cpu-small.yaml
model:
  scene_map:
    view_depth: 64        # as cpu-small-plain, which it starts from: pixels read at their surface (docs/models.md)
train:
  train_data: [data/looks/clear/train, data/looks/occluded/train]
  val_data: [data/looks/clear/val, data/looks/occluded/val]
  init_from: cpu-small-plain
  updates: 1000
  lr: 0.001
  warmup_updates: 50
  val_every: 500
  checkpoint_every: 250
