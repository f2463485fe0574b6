# cpu-small: 64 x 64 frames and small widths; about 20 minutes per encoder on a 2-core CPU.
# Data: activescene generate-suite --out data/cpu-small --resolution 64 --train 4000 --val 500 --test 1000 --workers 2
model:
  encoder: cnn_lstm
  resolution: 64
  channels: 32
  conv_layers: 4
  convlstm_conv_layers: 2
  recurrent_size: 256
  recurrent_skip: true    # cnn_lstm: the frame's CNN features beside the LSTM's output (see README)
  embedding: 256
  fc_layers: 2
  norm: batch
  head_hidden: 128
train:
  train_data: [data/cpu-small/clear/train, data/cpu-small/occluded/train]
  val_data: [data/cpu-small/clear/val, data/cpu-small/occluded/val]   # the val parts; test is for the final tables
  val_scenes: 100
  val_every: 1000
  clip_length: 18         # the evaluation's length (SPEC 6), so the LSTM is trained as far as it is read
  trajectory: sweep       # each clip circles one way, so hidden objects were usually seen earlier (README)
  batch_size: 8           # 8 x 18 frames: the same 144 frames per update as 16 x 9
  steps: 6000             # about 20 minutes for cnn or cnn_lstm alone on 2 cores (scripts/reproduce_cpu_small.sh)
  lr: 0.002               # twice the first preset's: both encoders gained on three seeds (README cpu-small results)
  warmup_steps: 200
  num_workers: 0          # on 2 cores a loader process slowed training by a fifth (it competes with both threads)
  log_every: 50
  checkpoint_every: 500
