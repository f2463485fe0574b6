# cpu-small-free: the cpu-small-plain model off the ring. It estimates its full camera pose from each frame
# (model.scene_map.pose_model: free: foot point, heading, height and tilt, from where the walls and depth lie in the frame) and
# takes the agent's own motion as an input (model.scene_map.odometry: every frame after the first is placed by dead reckoning
# from the first frame's estimate; the motion carries a 5% error, data.clips.ODOMETRY_NOISE), so it reads any rig
# with a 90 degree field of view (the ring, free poses, smooth drives: camera.rig, docs/world.md). Starts from the
# cpu-small-plain (the pose head starts fresh) and trains on ring, free and path scenes together. The dataset's
# poses are never an input. (Grey-walled rooms are left to cpu-small-uniform-walls-odometry: where nothing tells
# where the camera stands, a full-pose head learns the average place, the room's centre, and its map would start
# there, off the object disc.)
# Data: the cpu-small suite, and for each RIG in free, path:
#   activescene generate --out data/RIG --rig RIG --resolution 64 --split occluded --part train --scenes 2000 --workers 2
#   (and --part val --scenes 300, --part test --scenes 1000; scripts/reproduce_rigs.sh does all of it)
extends: cpu-small.yaml
model:
  scene_map:
    pose_model: free
    odometry: true
    view_depth: 64        # as cpu-small-plain, which it starts from (docs/models.md)
train:
  init_from: cpu-small-plain
  train_data: [data/cpu-small/clear/train, data/cpu-small/occluded/train, data/free/occluded/train,
               data/path/occluded/train]
  val_data: [data/cpu-small/occluded/val, data/free/occluded/val, data/path/occluded/val]
  updates: 2000
  lr: 0.001
  warmup_updates: 50
  val_every: 500
  checkpoint_every: 250
