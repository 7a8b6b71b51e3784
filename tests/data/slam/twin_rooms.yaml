name: twin_rooms
description: Two identical rooms side by side, joined by a door; each with a door to an alcove on its far side.
bounds: [-0.8, -0.2, 8.0, 3.4]
reward_scheme: obstacles
boxes:
  - {center: [3.6, 0.0], size: [8.4, 0.15]}
  - {center: [3.6, 3.2], size: [8.4, 0.15]}
  - {center: [0.0, 0.55], size: [0.15, 1.1]}
  - {center: [0.0, 2.6], size: [0.15, 1.2]}
  - {center: [3.6, 0.55], size: [0.15, 1.1]}
  - {center: [3.6, 2.6], size: [0.15, 1.2]}
  - {center: [7.2, 0.55], size: [0.15, 1.1]}
  - {center: [7.2, 2.6], size: [0.15, 1.2]}
  - {center: [-0.6, 1.6], size: [0.15, 3.2]}
  - {center: [7.8, 1.6], size: [0.15, 3.2]}
  - {center: [-0.3, 1.1], size: [0.6, 0.15]}
  - {center: [-0.3, 2.0], size: [0.6, 0.15]}
  - {center: [7.5, 1.1], size: [0.6, 0.15]}
  - {center: [7.5, 2.0], size: [0.6, 0.15]}
  - {center: [2.4, 2.5], size: [0.5, 0.3]}
  - {center: [6.0, 2.5], size: [0.5, 0.3]}
circles:
  - {center: [1.0, 0.8], radius: 0.2}
  - {center: [4.6, 0.8], radius: 0.2}
