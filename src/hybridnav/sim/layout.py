"""Names for the codes and columns of the kernel arrays (:class:`~hybridnav.sim.scene.Scene` packs them,
the kernels read them). Plain ints, so numba compiles them in as constants."""

from __future__ import annotations

# ---- materials: the row of PALETTE (scene.py) a surface is drawn with, and what the LiDAR/camera report hitting
MAT_WALL = 0
MAT_OBSTACLE = 1
MAT_MOVING = 2
MAT_GRID = 3
MAT_TARGET_BOX = 4
MAT_TARGET_TROPHY = 5

# ---- boxes (static ``boxes`` (B, 7) and moving ``dboxes`` (Db, 7)): centre, heading as cos/sin, half sizes, material
BOX_X, BOX_Y, BOX_COS, BOX_SIN, BOX_HALF_L, BOX_HALF_W, BOX_MAT = range(7)
# ---- circles (``circles`` (C, 4), ``dcircles`` (Dc, 4)): centre, radius, material
CIRCLE_X, CIRCLE_Y, CIRCLE_R, CIRCLE_MAT = range(4)

# ---- moving obstacles: shape (``m_kind``) and motion (``m_type``) codes
KIND_CIRCLE = 0
KIND_BOX = 1
MOTION_ORBIT = 1
MOTION_WAYPOINTS = 2
MOTION_RANDOM = 3
# ``m_params`` (K, 8) columns, by motion
#: orbit: centre (m), radius (m), angular rate (rad/s), phase at t = 0 (rad), the shape's yaw relative to the orbit
ORBIT_CX, ORBIT_CY, ORBIT_R, ORBIT_RATE, ORBIT_PHASE, ORBIT_YAW = range(6)
#: waypoint loop: speed along the loop (m/s), the shape's yaw (rad)
LOOP_SPEED, LOOP_YAW = range(2)
#: random walk: speed (m/s), heading noise (rad per sqrt(s)), the region it stays in (x0, y0, x1, y1 m),
#: 1 when it starts at ``m_wp[k, 0]`` (else anywhere in the region), the shape's yaw (rad)
WALK_SPEED, WALK_TURN_STD, WALK_X0, WALK_Y0, WALK_X1, WALK_Y1, WALK_HAS_START, WALK_YAW = range(8)

# ---- the target: ``tiers`` (n, 5) stacked shapes, bottom to top
TIER_SHAPE, TIER_HALF_L, TIER_HALF_W, TIER_Z0, TIER_Z1 = range(5)
#: ``tiers[t, TIER_SHAPE]``: a box (half sizes TIER_HALF_L x TIER_HALF_W) or a disc (radius TIER_HALF_L)
SHAPE_BOX = 0.0
SHAPE_DISC = 1.0

# ---- camera rendering: the floor and the sky behind everything (RGB)
FLOOR_RGB = (118, 104, 92)
SKY_RGB = (222, 224, 230)

#: the per-env random streams (:func:`hybridnav.sim.kernels.stream_key`): one per use, so that one does not shift
#: another
STREAM_LIDAR = 1
STREAM_SPAWN = 2
STREAM_WANDER = 3
STREAM_WANDER_INIT = 4
STREAM_DROPOUT = 5

#: the grid's metadata array ``gmeta`` (6,): origin x, origin y (m), cos and sin of the origin's yaw, resolution (m),
#: material
GRID_OX = 0
GRID_OY = 1
GRID_COS = 2
GRID_SIN = 3
GRID_RES = 4
GRID_MAT = 5
