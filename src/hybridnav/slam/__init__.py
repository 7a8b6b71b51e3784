"""Map construction: graph SLAM from a recorded drive (a 2D LiDAR and wheel odometry) to a ROS map_server map.

:mod:`~hybridnav.slam.logs` reads drives (CARMEN logs, ROS bags), :mod:`~hybridnav.slam.mapper` builds the
graph (keyframes, scan matching, loop closure, the final match of every scan) from :mod:`~hybridnav.slam.scan`
(pose algebra, scan filters and surfaces, likelihood fields) and :mod:`~hybridnav.slam.kernels`,
:mod:`~hybridnav.slam.loops` records its loop closures and says when a map is doubtful,
:mod:`~hybridnav.slam.ridge` weighs how firmly a match pins a pose down, :mod:`~hybridnav.slam.graph`
solves it with gtsam, :mod:`~hybridnav.slam.output` writes the map and the graph files,
:mod:`~hybridnav.slam.store` reads them back to continue a map, :mod:`~hybridnav.slam.metrics` scores a
trajectory (the benchmark's relation metric, ATE), :mod:`~hybridnav.slam.build` is ``hybridnav slam build``."""
