<?xml version="1.0"?>
<!-- Spatial 3R (anthropomorphic) arm of docs/method.md section 3: l1 = l2 = l3 = 0.3 m.
     Joint 1 turns about +z; joints 2 and 3 about -y of link 1 (positive angles lift).
     q1 = 0 points the arm's plane at +x; q = 0 stretches the arm horizontally.
     Limits: |q1| <= 105 deg, 0 <= q2 <= 150 deg, |q3| <= 180 deg; 3 rad/s per joint.
     Matches catchsim_client.control.arm3r.Arm3R. -->
<robot name="arm3r">
  <material name="grey"><color rgba="0.6 0.6 0.65 1"/></material>
  <material name="blue"><color rgba="0.2 0.35 0.8 1"/></material>
  <link name="base">
    <inertial><origin xyz="0 0 0"/><mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0 0 -0.4"/><geometry><cylinder radius="0.06" length="0.8"/></geometry>
      <material name="grey"/></visual>
  </link>
  <joint name="q1" type="revolute">
    <parent link="base"/><child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.8325957146" upper="1.8325957146" effort="50" velocity="3.0"/>
  </joint>
  <link name="link1">
    <inertial><origin xyz="0 0 0.15"/><mass value="0.5"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.0005"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.03" length="0.3"/></geometry>
      <material name="blue"/></visual>
  </link>
  <joint name="q2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="2.6179938780" effort="50" velocity="3.0"/>
  </joint>
  <link name="link2">
    <inertial><origin xyz="0.15 0 0"/><mass value="0.4"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/></inertial>
    <visual><origin xyz="0.15 0 0" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.025" length="0.3"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0.15 0 0" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.025" length="0.3"/></geometry></collision>
  </link>
  <joint name="q3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-3.1415926536" upper="3.1415926536" effort="30" velocity="3.0"/>
  </joint>
  <link name="link3">
    <inertial><origin xyz="0.15 0 0"/><mass value="0.3"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0023" iyz="0" izz="0.0023"/></inertial>
    <visual><origin xyz="0.15 0 0" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.02" length="0.3"/></geometry><material name="blue"/></visual>
    <collision><origin xyz="0.15 0 0" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.02" length="0.3"/></geometry></collision>
  </link>
  <joint name="ee_joint" type="fixed">
    <parent link="link3"/><child link="end_effector"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
  </joint>
  <link name="end_effector">
    <inertial><origin xyz="0 0 0"/><mass value="0.01"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
    <visual><geometry><sphere radius="0.03"/></geometry><material name="grey"/></visual>
  </link>
</robot>
