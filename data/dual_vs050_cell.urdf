<?xml version="1.0" encoding="UTF-8"?>
<!--
  Dual-arm two-port laparoscopic cell: two DENSO VS050 arms on one base.
  Kinematics only (no meshes, no inertias). Units: m, rad, rad/s.
  Written for the hqp crate; see data/README.md for the geometry and sources.

  world : on the mounting plane of both arm bases, midway between them;
          x towards the patient, z up, y to arm A's side.
  a_*   : arm A (endoscope through trocar A), base at (0, +0.3, 0), yawed
          -26.2621 deg so trocar A lies at (0.565, 0, 0.268) in a_base_link.
  b_*   : arm B (instrument through trocar B), mirror image: base at (0, -0.3, 0),
          yawed +26.2621 deg.
  Each arm's chain (a_joint_1..a_joint_6, a_J1..a_J6, a_flange) is copied
  unchanged from data/vs050.urdf with an a_/b_ prefix; its world->base_link
  joint (joint_w) is replaced by the mount joint a_mount / b_mount.
  trocar_a, trocar_b, target: fixed, world-aligned points (no joints).
-->
<robot name="dual_vs050_cell">

  <link name="world"/>
  <link name="trocar_a"/>
  <link name="trocar_b"/>
  <link name="target"/>

  <link name="a_base_link"/>
  <link name="a_J1"/>
  <link name="a_J2"/>
  <link name="a_J3"/>
  <link name="a_J4"/>
  <link name="a_J5"/>
  <link name="a_J6"/>
  <link name="a_flange"/>

  <link name="b_base_link"/>
  <link name="b_J1"/>
  <link name="b_J2"/>
  <link name="b_J3"/>
  <link name="b_J4"/>
  <link name="b_J5"/>
  <link name="b_J6"/>
  <link name="b_flange"/>

  <!-- Trocar points (remote centres of motion), 0.10 m apart, and the nominal
       target where both shaft axes meet at a 60 deg manipulation angle. -->
  <joint name="trocar_a_joint" type="fixed">
    <parent link="world"/>
    <child link="trocar_a"/>
    <origin xyz="0.506680372621636 0.05 0.268" rpy="0 0 0"/>
  </joint>

  <joint name="trocar_b_joint" type="fixed">
    <parent link="world"/>
    <child link="trocar_b"/>
    <origin xyz="0.506680372621636 -0.05 0.268" rpy="0 0 0"/>
  </joint>

  <joint name="target_joint" type="fixed">
    <parent link="world"/>
    <child link="target"/>
    <origin xyz="0.556680372621636 0 0.19728932188134524" rpy="0 0 0"/>
  </joint>

  <!-- Arm A (endoscope) mount -->
  <joint name="a_mount" type="fixed">
    <parent link="world"/>
    <child link="a_base_link"/>
    <origin xyz="0 0.3 0" rpy="0 0 -0.458359879122064"/>
  </joint>

  <!-- J1: base rotation, +/-170 deg -->
  <joint name="a_joint_1" type="revolute">
    <parent link="a_base_link"/>
    <child link="a_J1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967059728" upper="2.967059728" velocity="3.926990817" effort="1"/>
  </joint>

  <!-- J2: shoulder, +/-120 deg; axis 345 mm above base -->
  <joint name="a_joint_2" type="revolute">
    <parent link="a_J1"/>
    <child link="a_J2"/>
    <origin xyz="0 0 0.345" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.094395102" velocity="2.617993878" effort="1"/>
  </joint>

  <!-- J3: elbow, -120/+151 deg (VS-050); upper arm 250 mm -->
  <joint name="a_joint_3" type="revolute">
    <parent link="a_J2"/>
    <child link="a_J3"/>
    <origin xyz="0 0 0.250" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.635447171" velocity="2.858325716" effort="1"/>
  </joint>

  <!-- J4: forearm roll, +/-270 deg; axis offset -10 mm in x, wrist centre 255 mm above elbow -->
  <joint name="a_joint_4" type="revolute">
    <parent link="a_J3"/>
    <child link="a_J4"/>
    <origin xyz="-0.010 0 0.255" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.712388980" upper="4.712388980" velocity="3.926990817" effort="1"/>
  </joint>

  <!-- J5: wrist pitch, +/-120 deg; at the wrist centre -->
  <joint name="a_joint_5" type="revolute">
    <parent link="a_J4"/>
    <child link="a_J5"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.094395102" velocity="3.021688534" effort="1"/>
  </joint>

  <!-- J6: flange roll, +/-360 deg; flange face 70 mm beyond the wrist centre -->
  <joint name="a_joint_6" type="revolute">
    <parent link="a_J5"/>
    <child link="a_J6"/>
    <origin xyz="0 0 0.070" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" velocity="6.283185307" effort="1"/>
  </joint>

  <!-- Mechanical interface (flange face centre); identical to the J6 frame in all sources -->
  <joint name="a_flange_joint" type="fixed">
    <parent link="a_J6"/>
    <child link="a_flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <!-- Arm B (instrument) mount -->
  <joint name="b_mount" type="fixed">
    <parent link="world"/>
    <child link="b_base_link"/>
    <origin xyz="0 -0.3 0" rpy="0 0 0.458359879122064"/>
  </joint>

  <!-- J1: base rotation, +/-170 deg -->
  <joint name="b_joint_1" type="revolute">
    <parent link="b_base_link"/>
    <child link="b_J1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967059728" upper="2.967059728" velocity="3.926990817" effort="1"/>
  </joint>

  <!-- J2: shoulder, +/-120 deg; axis 345 mm above base -->
  <joint name="b_joint_2" type="revolute">
    <parent link="b_J1"/>
    <child link="b_J2"/>
    <origin xyz="0 0 0.345" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.094395102" velocity="2.617993878" effort="1"/>
  </joint>

  <!-- J3: elbow, -120/+151 deg (VS-050); upper arm 250 mm -->
  <joint name="b_joint_3" type="revolute">
    <parent link="b_J2"/>
    <child link="b_J3"/>
    <origin xyz="0 0 0.250" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.635447171" velocity="2.858325716" effort="1"/>
  </joint>

  <!-- J4: forearm roll, +/-270 deg; axis offset -10 mm in x, wrist centre 255 mm above elbow -->
  <joint name="b_joint_4" type="revolute">
    <parent link="b_J3"/>
    <child link="b_J4"/>
    <origin xyz="-0.010 0 0.255" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.712388980" upper="4.712388980" velocity="3.926990817" effort="1"/>
  </joint>

  <!-- J5: wrist pitch, +/-120 deg; at the wrist centre -->
  <joint name="b_joint_5" type="revolute">
    <parent link="b_J4"/>
    <child link="b_J5"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.094395102" velocity="3.021688534" effort="1"/>
  </joint>

  <!-- J6: flange roll, +/-360 deg; flange face 70 mm beyond the wrist centre -->
  <joint name="b_joint_6" type="revolute">
    <parent link="b_J5"/>
    <child link="b_J6"/>
    <origin xyz="0 0 0.070" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" velocity="6.283185307" effort="1"/>
  </joint>

  <!-- Mechanical interface (flange face centre); identical to the J6 frame in all sources -->
  <joint name="b_flange_joint" type="fixed">
    <parent link="b_J6"/>
    <child link="b_flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

</robot>
