name: map2
description: >-
  Paper map 2 (static obstacles): map 1 plus four cylinders of radius 0.15 m at (+-1, +-1).
attribution: Geometry of turtlebot3_gazebo/models/turtlebot3_dqn_world (ROBOTIS, Apache-2.0).
bounds: [-2.5, -2.5, 2.5, 2.5]
reward_scheme: obstacles
boxes:
  - {center: [0.0, 2.425], size: [5.0, 0.15]}
  - {center: [0.0, -2.425], size: [5.0, 0.15]}
  - {center: [2.425, 0.0], size: [0.15, 5.0]}
  - {center: [-2.425, 0.0], size: [0.15, 5.0]}
circles:
  - {center: [1.0, 1.0], radius: 0.15}
  - {center: [-1.0, 1.0], radius: 0.15}
  - {center: [-1.0, -1.0], radius: 0.15}
  - {center: [1.0, -1.0], radius: 0.15}
# a fixed 50 s limit (500 steps of 0.1 s), as every Table 1 figure was measured; maps that set none get one
# from each episode's shortest path (TaskConfig.step_limit)
env_defaults:
  task: {max_steps: 500}
