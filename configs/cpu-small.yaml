# cpu-small: 64 x 64 frames and small widths for a 2-core CPU. The main model is scene_map (a top-down map
# memory read by place, docs/models.md) with per-pixel class supervision; the thesis's encoders train with
# the same recipe (model.encoder=cnn | cnn_lstm | convlstm). 4,000 updates: about 54 minutes alone on 2 cores
# (README "Results"; scripts/reproduce_cpu_small.sh trains two runs side by side, one thread each).
# Data: activescene generate-suite --out data/cpu-small --resolution 64 --train 4000 --val 500 --test 1000 --workers 2
model:
  encoder: scene_map
  resolution: 64
  channels: 64            # scene_map: its quarter-resolution convolutions; the thesis's encoders: every convolution
  conv_layers: 4
  convlstm_conv_layers: 2
  recurrent_size: 256
  recurrent_skip: true    # cnn_lstm: the frame's CNN features beside the LSTM's output (docs/experiments.md)
  embedding: 256
  fc_layers: 2
  norm: batch
  head_hidden: 128
  dense_weight: 1.0       # per-pixel class loss on every encoder's convolutional features (docs/models.md)
train:
  train_data: [data/cpu-small/clear/train, data/cpu-small/occluded/train]
  val_data: [data/cpu-small/clear/val, data/cpu-small/occluded/val]   # the val parts; test is for the final tables
  val_scenes: 100
  val_every: 500
  clip_length: 18         # the evaluation's length (docs/evaluation.md), so the memory is trained as far as it is read
  trajectory: sweep       # each clip circles one way, so hidden objects were usually seen earlier (docs/training.md)
  batch_size: 8           # 8 x 18 frames: 144 frames per update
  updates: 4000
  lr: 0.002
  warmup_updates: 200
  num_workers: 0          # on 2 cores a loader process takes a core from training
  log_every: 50
  checkpoint_every: 500
