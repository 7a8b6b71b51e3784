name: irsim_world
description: >-
  The world of IR-SIM's robot_world example (shared/data/peers/irsim_robot_world.yaml), for speed comparisons:
  a 10 m square boundary, three static obstacles, four wandering obstacles at 0.2 m/s, and the peer's robot
  (radius 0.2 m, v <= 1 m/s, |w| <= 1 rad/s, 0.3 s step) with a 180-beam 180-degree LiDAR to 7 m,
  noise std 0.08 m. IR-SIM draws the wanderers' shapes at random; here they are two circles and two boxes of
  the same sizes.
attribution: World layout after IR-SIM (hanruihua/ir-sim, MIT) example robot_world.yaml; re-described here.
bounds: [0.0, 0.0, 10.0, 10.0]
reward_scheme: obstacles
lines:
  - {vertices: [[0, 0], [10, 0], [10, 10], [0, 10]], closed: true}
circles:
  - {center: [5.0, 2.0], radius: 0.8}
boxes:
  - {center: [8.0, 5.0], size: [1.0, 1.2], yaw: 1.0}
  - {center: [1.0, 8.0], size: [0.5, 2.1], yaw: 1.3}
moving:
  - {shape: circle, radius: 0.6, motion: {type: random_walk, speed_mps: 0.2, region: [0, 0, 10, 10]}}
  - {shape: circle, radius: 0.8, motion: {type: random_walk, speed_mps: 0.2, region: [0, 0, 10, 10]}}
  - {shape: box, size: [1.2, 0.8], motion: {type: random_walk, speed_mps: 0.2, region: [0, 0, 10, 10]}}
  - {shape: box, size: [1.0, 1.0], motion: {type: random_walk, speed_mps: 0.2, region: [0, 0, 10, 10]}}
env_defaults:
  dt_s: 0.3
  robot: {radius_m: 0.2, min_v_mps: 0.0, max_v_mps: 1.0, max_w_radps: 1.0}
  lidar: {beams: 180, fov_deg: 180.0, min_range_m: 0.0, max_range_m: 7.0, noise_std_m: 0.08}
  task: {reach_radius_m: 0.3, max_steps: 300}
