# cpu-small-active: where to look next, learned on top of the frozen cpu-small-plain scene model
# (the bundled cpu-small before the randomised-look model took the name; docs/query.md, "Bundled models") (docs/active.md).
# The Q stream scores each move by the map as the move's target view would see it (model.q_head: views) and is
# regressed on the return every move really brings: tried on the pre-rendered views and continued by a sweep
# (q_target: rollout); the scene model does not change. Needs data/cpu-small/occluded/{train,val}.
extends: cpu-small.yaml
model:
  scene_map:
    view_depth: 64        # as cpu-small-plain, which it starts from: pixels read at their surface (docs/models.md)
  q_values: true
  q_head: views
  q_margin: 0.1            # greedy keeps sweeping unless another move leads by more (chosen on val, docs/active.md)
train:
  train_data: [data/cpu-small/occluded/train]
  val_data: [data/cpu-small/occluded/val]
  val_scenes: 100
  val_every: 400
  init_from: cpu-small-plain     # the bundled scene model (or a run folder)
  active: true
  q_target: rollout
  reward: success
  horizon: 4
  target_frames: 4
  gamma: 1.0
  episode_frames: 14
  batch_size: 8            # scenes per update, each watched from episodes_per_scene starts
  episodes_per_scene: 4
  epsilon_decay: 0.999
  epsilon_floor: 0.1
  updates: 1200
  lr: 0.001
  warmup_updates: 50
  log_every: 25
  checkpoint_every: 100
