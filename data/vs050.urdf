<?xml version="1.0" encoding="UTF-8"?>
<!--
  DENSO VS050 (VS-050), 6-DOF, kinematics only (no meshes, no inertias).
  Units: m, rad, rad/s. Every joint origin has rpy = 0; at q = 0 the arm stands
  straight up and every joint frame is aligned with the base frame.

  Written for the hqp crate from the facts collected in the project's
  vs050-kinematics fact sheet (sources: Colan's CoIKS / CoIKS-Surg URDFs,
  denso_arm_control, the RoboDK modified-DH table and dqrobotics' Denso-format
  parameters, which agree on the geometry to < 1e-12 m).
  Joint 3 uses the VS-050 range -120/+151 deg (the -125/+155 deg found in some
  files is the VS-060 range). Velocity limits are the published Denso values
  shared with the VS-060 and are unverified for the VS-050. effort="1" is a
  placeholder, not a torque limit.

  Flange at q = 0: (-0.010, 0, 0.920); at q = (0, 0, pi/2, 0, 0, 0): (0.325, 0, 0.605).
-->
<robot name="vs050">

  <link name="world"/>
  <link name="base_link"/>
  <link name="J1"/>
  <link name="J2"/>
  <link name="J3"/>
  <link name="J4"/>
  <link name="J5"/>
  <link name="J6"/>
  <link name="flange"/>

  <joint name="joint_w" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <!-- J1: base rotation, +/-170 deg -->
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="J1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967059728" upper="2.967059728" velocity="3.926990817" effort="1"/>
  </joint>

  <!-- J2: shoulder, +/-120 deg; axis 345 mm above base -->
  <joint name="joint_2" type="revolute">
    <parent link="J1"/>
    <child link="J2"/>
    <origin xyz="0 0 0.345" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.094395102" velocity="2.617993878" effort="1"/>
  </joint>

  <!-- J3: elbow, -120/+151 deg (VS-050); upper arm 250 mm -->
  <joint name="joint_3" type="revolute">
    <parent link="J2"/>
    <child link="J3"/>
    <origin xyz="0 0 0.250" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.635447171" velocity="2.858325716" effort="1"/>
  </joint>

  <!-- J4: forearm roll, +/-270 deg; axis offset -10 mm in x, wrist centre 255 mm above elbow -->
  <joint name="joint_4" type="revolute">
    <parent link="J3"/>
    <child link="J4"/>
    <origin xyz="-0.010 0 0.255" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.712388980" upper="4.712388980" velocity="3.926990817" effort="1"/>
  </joint>

  <!-- J5: wrist pitch, +/-120 deg; at the wrist centre -->
  <joint name="joint_5" type="revolute">
    <parent link="J4"/>
    <child link="J5"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.094395102" velocity="3.021688534" effort="1"/>
  </joint>

  <!-- J6: flange roll, +/-360 deg; flange face 70 mm beyond the wrist centre -->
  <joint name="joint_6" type="revolute">
    <parent link="J5"/>
    <child link="J6"/>
    <origin xyz="0 0 0.070" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" velocity="6.283185307" effort="1"/>
  </joint>

  <!-- Mechanical interface (flange face centre); identical to the J6 frame in all sources -->
  <joint name="flange_joint" type="fixed">
    <parent link="J6"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

</robot>
