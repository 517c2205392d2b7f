# The dissertation's kinematic study arm (docs/method.md section 3) as a server scene: a spatial
# 3R arm on a 0.8 m post (shoulder at 1.1 m) facing a thrower 3 to 4 m away on +x.
# Joint names q1..q3 follow catchsim_client.control.arm3r; home is the best-manipulability
# posture (0, 35.26 deg, -70.53 deg). The aim sphere sits in front of and above the
# shoulder, where the arm can reach with 0 <= q2 <= 150 deg; 20 % of throws aim outside.
id: catch_3r
description: >
  Spatial 3R arm (l1 = l2 = l3 = 0.3 m, |q1| <= 105 deg, 0 <= q2 <= 150 deg,
  |q3| <= 180 deg, 3 rad/s), catch radius 5 cm, drag-free ball, thrower 3 to 4 m away.
physics:
  physics_dt: 0.0025
  control_dt: 0.01
  gravity: 9.810665
ball:
  radius: 0.035
  mass: 0.057
  # The method treats ball and hand as points: the ball passes through the links, and the
  # catch rule alone decides (otherwise the forearm knocks away balls the hand would catch)
  collide_with_robot: false
robot:
  name: arm3r
  urdf: urdf/arm3r.urdf
  base_position: [0.0, 0.0, 0.8]
  joints:
    - {name: q1, max_velocity: 3.0}
    - {name: q2, max_velocity: 3.0}
    - {name: q3, max_velocity: 3.0}
  home: [0.0, 0.6154797087, -1.2309594173]
  end_effector_link: end_effector
  position_gain: 0.5
catch:
  radius: 0.05
throws:
  distance: [3.0, 4.0]
  speed: [4.0, 7.0]
  flight_time: [0.5, 1.2]
  aim_center: [0.3, 0.0, 1.3]
  aim_radius: 0.3
  outside_fraction: 0.2
  outside_radius: 0.7
  aim_min_height: 0.6
camera:
  mode: ideal
  rate_hz: 100.0
privileges:
  allow_ground_truth: true
