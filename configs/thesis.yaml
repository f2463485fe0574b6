# thesis: 128 x 128 frames, the thesis's layer sizes and data scale, for a GPU.
# Data (about 16 GB): activescene generate-suite --out data/thesis --workers 8
# Train on one GPU:    activescene train --config configs/thesis.yaml --out runs/thesis-cnn_lstm
# or on N GPUs:        torchrun --nproc_per_node N -m activescene train --config configs/thesis.yaml --out ...
# The original needed about 600,000 RMSprop updates at lr 1e-5; this preset aims at a tenth with AdamW.
model:
  encoder: cnn_lstm
  resolution: 128
  channels: 128
  conv_layers: 5          # conv 4->128 k7 s2, three 128->128 k5 s2, 128->128 k3 s2: 2048 features at 128 px
  convlstm_conv_layers: 3
  recurrent_size: 2048
  embedding: 2048
  fc_layers: 4
  norm: batch             # the original's BatchNorm between the fully connected layers
  head_hidden: 512
train:
  train_data: [data/thesis/clear/train, data/thesis/occluded/train]
  val_data: [data/thesis/clear/val, data/thesis/occluded/val]   # the val parts; test is for the final tables
  val_scenes: 200
  val_every: 2000
  batch_size: 32
  clip_length: 9
  updates: 60000
  optimizer: adamw
  lr: 0.0003
  warmup_updates: 1000
  num_workers: 8
  log_every: 50
  checkpoint_every: 2000
