# smoke: the whole pipeline in a few minutes on a laptop's CPU, to see it work end to end (not to get numbers).
# The cpu-small recipe at 32 x 32, a quarter of its widths, 150 updates. Data and the run, from the repo root:
#   activescene generate-suite --out data/smoke --resolution 32 --train 200 --val 20 --test 50 --workers 2
#   activescene train --config configs/smoke.yaml --out runs/smoke && activescene evaluate runs/smoke --data data/smoke
extends: cpu-small.yaml
model:
  resolution: 32
  channels: 32
  recurrent_size: 64
  embedding: 64
  head_hidden: 64
train:
  train_data: [data/smoke/clear/train, data/smoke/occluded/train]
  val_data: [data/smoke/clear/val, data/smoke/occluded/val]
  val_scenes: 20
  val_every: 50
  batch_size: 4
  updates: 150
  warmup_updates: 20
  log_every: 10
  checkpoint_every: 50
