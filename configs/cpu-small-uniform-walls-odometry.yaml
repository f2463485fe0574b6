# cpu-small-uniform-walls-odometry: the wall question's other half (docs/world.md). The same fine-tuning as
# cpu-small-uniform-walls (1,000 updates from cpu-small-plain on occluded rooms with all walls one grey), with the
# agent's own motion as an input (model.scene_map.odometry: each frame after the first is placed by dead reckoning from the
# first frame's pose estimate, the motion carrying a 5% error, data.clips.ODOMETRY_NOISE). Nothing then needs
# the walls to tell where the camera stands.
# Needs data/uniform/occluded/{train,val} (see cpu-small-uniform-walls.yaml).
extends: cpu-small-uniform-walls.yaml
model:
  scene_map:
    odometry: true
