# cpu-small-cluttered: cpu-small-free in the cluttered split's room (docs/world.md: 6 to 10 objects over a
# 3.4 m square among 3 to 5 occluders, seen from the 4 x 4 x 8 pose lattice), for seek and census
# (docs/active.md). Its map covers +-2 m in 32 x 32 cells (the 0.125 m cells of cpu-small's 16 over +-1 m, so
# every weight of cpu-small-free fits and starts from it); clips are robots' random walks on the lattice's
# moves (train.trajectory: lattice), with the agent's motion and its 5% error as the model's odometry.
# Data (64 x 64, the lattice is the cluttered split's default rig):
#   activescene generate --out data/cluttered --split cluttered --part train --scenes 2000 --resolution 64 --workers 2
#   (and --part val --scenes 2000: python scripts/active_gate.py run makes it)
extends: cpu-small-free.yaml
model:
  scene_map:
    size: 32
    extent: 2.0
train:
  init_from: cpu-small-free
  train_data: [data/cluttered/cluttered/train]
  val_data: [data/cluttered/cluttered/val]
  trajectory: lattice
  clip_length: 10
  updates: 800
  lr: 0.001
  warmup_updates: 50
  val_every: 400
  checkpoint_every: 100
