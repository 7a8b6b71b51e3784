# Clearpath Jackal with a Hokuyo UST-10 on its front mount: the robot of the BARN benchmark.
# Every figure's source is in profiles/SOURCE.md; [n] below names the entry.
description: Clearpath Jackal (differential skid steer) with a Hokuyo UST-10 LiDAR, as BARN simulates it
robot:
  name: jackal
  # [11] jackal.urdf.xacro: the chassis collision box is 0.420 x 0.310 m about base_link; the four wheel
  # collision cylinders (radius 0.098 m, width 0.040 m) sit at x +-wheelbase/2 = +-0.131 m, y +-track/2 =
  # +-0.18780 m, so they reach 0.229 m fore and aft and 0.2078 m to the sides. The outline is the chassis with
  # the wheels and the hub between them (the 0.013 m gap from chassis to wheel is bridged): larger than BARN's
  # 0.42 x 0.33 m costmap footprint [13], which is what the navigator plans with, padded
  footprint: [[0.229, -0.2078], [0.229, -0.155], [0.21, -0.155], [0.21, 0.155], [0.229, 0.155],
              [0.229, 0.2078], [0.033, 0.2078], [0.033, 0.155], [-0.033, 0.155], [-0.033, 0.2078],
              [-0.229, 0.2078], [-0.229, 0.155], [-0.21, 0.155], [-0.21, -0.155], [-0.229, -0.155],
              [-0.229, -0.2078], [-0.033, -0.2078], [-0.033, -0.155], [0.033, -0.155], [0.033, -0.2078]]
  drive: differential      # [11] four wheels, skid steer, driven as a differential drive [12]
  wheel_base_m: 0.262      # [11]
  track_m: 0.37559         # [11]
  min_v_mps: -2.0          # [12] jackal_control control.yaml: linear max_velocity 2.0 (min defaults to -max)
  max_v_mps: 2.0
  max_w_radps: 4.0         # [12] angular max_velocity 4.0
  acc_lim_v_mps2: 20.0     # [12] linear max_acceleration 20.0
  acc_lim_w_radps2: 25.0   # [12] angular max_acceleration 25.0
lidar:
  beams: 720               # [14] hokuyo_ust10.urdf.xacro: 720 samples over -2.35619 .. 2.35619 rad
  fov_deg: 270.0           # [14] (2 x 2.35619 rad)
  min_range_m: 0.1         # [14] 0.1-30 m
  max_range_m: 30.0
  noise_std_m: 0.001       # [14] Gaussian noise, 1 mm
  # [11, 14] front_mount is 0.120 m ahead of the chassis centre on its top (0.184 m above base_link); the scan's
  # focal point 0.0474 m above the bracket; base_link 0.0635 m above the floor (wheel radius 0.098 less the
  # wheels' 0.0345 m offset): 0.295 m up
  height_m: 0.295
  mount_x_m: 0.12
  mount_y_m: 0.0
camera:
  width: 160               # BARN gives the navigator no camera; a forward camera for hybridnav's camera methods
  height: 120              # (a choice, not the hardware's)
  hfov_deg: 60.0
  height_m: 0.3
  mount_x_m: 0.2
dt_s: 0.05                 # [13] BARN's move_base runs its controller at 20 Hz
