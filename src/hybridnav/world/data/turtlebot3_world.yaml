name: turtlebot3_world
description: The TurtleBot3 world (hexagonal arena with pillars), the ROS map from turtlebot3_navigation.
attribution: >-
  map.pgm and map.yaml copied verbatim from ROBOTIS-GIT/turtlebot3 (noetic @ 4ae959ea6a52415c90bf752d2b76e3e28f8a87e2),
  turtlebot3_navigation/maps/, Apache-2.0.
bounds: [-3.0, -2.7, 2.8, 2.65]
reward_scheme: obstacles
unknown_is_occupied: true
grid: {ros_map: turtlebot3_world/map.yaml}
env_defaults:
  task: {max_steps: 1000}
