# cpu-small-noise: the cpu-small-plain model fine-tuned on frames seen through a consumer depth camera's errors
# (train.sensor_noise, activescene.data.sensor, docs/world.md "Sensor noise"): each training clip's noise level is
# drawn from 0 (clean) to 2 (twice the Kinect-class figures), so one model reads clean and noisy frames. Starts from
# cpu-small-plain; the val clips stay clean. Needs data/cpu-small/{clear,occluded}/{train,val}.
extends: cpu-small.yaml
model:
  scene_map:
    view_depth: 64        # as cpu-small-plain, which it starts from: pixels read at their surface (docs/models.md)
train:
  init_from: cpu-small-plain
  sensor_noise: kinect@0-2
  updates: 1000
  lr: 0.001
  warmup_updates: 50
  val_every: 500
  checkpoint_every: 250
