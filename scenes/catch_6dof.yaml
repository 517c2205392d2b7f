# The default scene: a 6-DOF xArm6 on a 0.6 m pedestal facing a thrower 3 to 4 m away on +x.
# All values SI (m, s, rad, kg); world frame z up, floor at z = 0.
id: catch_6dof
description: >
  xArm6 (white variant, no red link) on a pedestal, catch zone 5 cm in front of the flange,
  a 7 cm ball, a thrower's hand 3 to 4 m away, a depth camera beside the robot.
physics:
  physics_dt: 0.0025      # 400 Hz physics
  control_dt: 0.01        # 100 Hz control: 4 physics steps per control step
  gravity: 9.810665
ball:
  name: ball
  radius: 0.035
  mass: 0.057
  restitution: 0.6
  drag:
    enabled: false
robot:
  name: xarm6
  urdf: "pybullet_data:xarm/xarm6_robot_white.urdf"
  base_position: [0.0, 0.0, 0.6]
  base_rpy: [0.0, 0.0, 0.0]
  joints:
    - {name: joint1, max_velocity: 3.14, max_effort: 50.0}
    - {name: joint2, max_velocity: 3.14, max_effort: 50.0}
    - {name: joint3, max_velocity: 3.14, max_effort: 32.0}
    - {name: joint4, max_velocity: 3.14, max_effort: 32.0}
    - {name: joint5, max_velocity: 3.14, max_effort: 32.0}
    - {name: joint6, max_velocity: 3.14, max_effort: 20.0}
  home: [0.0, -0.3, -0.9, 0.0, -0.4, 0.0]
  end_effector_link: link6
  catch_offset: [0.0, 0.0, 0.05]
catch:
  radius: 0.05
throws:
  distance: [3.0, 4.0]
  speed: [4.0, 7.0]
  flight_time: [0.5, 1.2]
  aim_center: [0.35, 0.0, 1.1]
  aim_radius: 0.45
  outside_fraction: 0.2
camera:
  name: depth_camera
  mode: render
  width: 160
  height: 120
  fov_deg: 43.0
  near: 0.4
  far: 8.0
  rate_hz: 30.0
  position: [2.0, -4.0, 1.5]     # side view: thrower and catch zone both in the frame
  target: [2.0, 0.0, 1.3]
privileges:
  allow_ground_truth: true
