name: aws_small_house
description: The AWS RoboMaker small house, mapped with a TurtleBot3 Waffle Pi.
attribution: >-
  map.pgm and map.yaml copied verbatim from aws-robotics/aws-robomaker-small-house-world
  (ros1 @ dd44be6205b2e6577bf641300dacc1699cb2ca81), maps/turtlebot3_waffle_pi/, MIT-0, (c) 2019 Amazon.com.
bounds: [-9.4, -5.8, 9.55, 5.6]
reward_scheme: obstacles
unknown_is_occupied: true
grid: {ros_map: aws_small_house/map.yaml}
env_defaults:
  task: {max_steps: 2000}
