name: map3
description: >-
  Paper map 3 (moving obstacles): the four cylinders of map 2 orbit the centre together, one turn per 40 s
  (orbit radius sqrt(2) m, so each moves at about 0.22 m/s). Env option obstacle_motion=wander makes them
  wander randomly instead (the paper calls them "randomly moving").
attribution: Geometry of turtlebot3_gazebo/models/turtlebot3_dqn_world (ROBOTIS, Apache-2.0).
bounds: [-2.5, -2.5, 2.5, 2.5]
reward_scheme: obstacles
boxes:
  - {center: [0.0, 2.425], size: [5.0, 0.15]}
  - {center: [0.0, -2.425], size: [5.0, 0.15]}
  - {center: [2.425, 0.0], size: [0.15, 5.0]}
  - {center: [-2.425, 0.0], size: [0.15, 5.0]}
moving:
  - {shape: circle, radius: 0.15, motion: {type: orbit, center: [0, 0], radius: 1.4142135623730951, period_s: 40, phase_deg: 45}}
  - {shape: circle, radius: 0.15, motion: {type: orbit, center: [0, 0], radius: 1.4142135623730951, period_s: 40, phase_deg: 135}}
  - {shape: circle, radius: 0.15, motion: {type: orbit, center: [0, 0], radius: 1.4142135623730951, period_s: 40, phase_deg: 225}}
  - {shape: circle, radius: 0.15, motion: {type: orbit, center: [0, 0], radius: 1.4142135623730951, period_s: 40, phase_deg: 315}}
# a fixed 50 s limit (500 steps of 0.1 s), as every Table 1 figure was measured; maps that set none get one
# from each episode's shortest path (TaskConfig.step_limit)
env_defaults:
  task: {max_steps: 500}
