name: map1
description: >-
  Paper map 1 (obstacle-free), the TurtleBot3 machine-learning stage 1: a square arena of four walls
  5 m long and 0.15 m thick centred at +-2.425 m, so the free interior is 4.7 m x 4.7 m.
attribution: Geometry of turtlebot3_gazebo/models/turtlebot3_dqn_world (ROBOTIS, Apache-2.0).
bounds: [-2.5, -2.5, 2.5, 2.5]
reward_scheme: map1
boxes:
  - {center: [0.0, 2.425], size: [5.0, 0.15]}
  - {center: [0.0, -2.425], size: [5.0, 0.15]}
  - {center: [2.425, 0.0], size: [0.15, 5.0]}
  - {center: [-2.425, 0.0], size: [0.15, 5.0]}
# a fixed 50 s limit (500 steps of 0.1 s), as every Table 1 figure was measured; maps that set none get one
# from each episode's shortest path (TaskConfig.step_limit)
env_defaults:
  task: {max_steps: 500}
