<?xml version="1.0" encoding="UTF-8"?>
<!--
  Three-arm, three-port laparoscopic cell: three DENSO VS050 arms on one
  base, an endoscope holder between two instrument holders. Kinematics only
  (no meshes, no inertias). Units: m, rad, rad/s. Written for the hqp crate
  (issue 26); see data/README.md for the geometry and its sources.

  world : on the mounting plane of the arm bases; x towards the patient,
          z up, y to arm A's side (as in dual_vs050_cell.urdf).
  a_*, b_ : the instrument arms, exactly as arms A and B of
          dual_vs050_cell.urdf: bases at (0, +-0.3, 0) yawed -+26.2621 deg,
          trocars A and B at (0.50668, +-0.05, 0.268), 0.10 m apart (working
          ports: "not more than 15 cm" apart), shaft axes meeting at `target`
          at a 60 deg manipulation angle (45-75 deg recommended), each
          tilted 45 deg from vertical.
  s_*   : the scope arm, base at (-0.067653, 0, 0), not yawed, so the seed
          trial's q0 (0, 0.45726, 1.37470, 0, 0.61150, -pi/2) holds its shaft
          in the world x-z plane, 40 deg from vertical, through trocar S at
          (0.565, 0, 0.268) in s_base_link = (0.497347, 0, 0.268) in world.
          Trocar S is placed on that shaft line so the line passes through
          `target`: the telescope port lies behind and between the working
          ports (the "baseball diamond": scope port, two working ports,
          target in front), 5.09 cm from each (telescope to instrument port
          "not less than 5 cm"). The lens, 50 mm past trocar S, looks at
          `target` from 42.3 mm, 54 mm above the tissue plane z = 0.176.
  Each arm's chain is copied unchanged from data/vs050.urdf with an a_, b_
  or s_ prefix; its world->base_link joint (joint_w) is replaced by the
  mount joint a_mount / b_mount / s_mount.
  trocar_a, trocar_b, trocar_s, target: fixed, world-aligned points.
-->
<robot name="three_vs050_cell">

  <link name="world"/>
  <link name="trocar_a"/>
  <link name="trocar_b"/>
  <link name="trocar_s"/>
  <link name="target"/>

  <link name="s_base_link"/>
  <link name="s_J1"/>
  <link name="s_J2"/>
  <link name="s_J3"/>
  <link name="s_J4"/>
  <link name="s_J5"/>
  <link name="s_J6"/>
  <link name="s_flange"/>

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

  <!-- Trocar points (remote centres of motion) -->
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

  <joint name="trocar_s_joint" type="fixed">
    <parent link="world"/>
    <child link="trocar_s"/>
    <origin xyz="0.4973470686919775 0 0.268" rpy="0 0 0"/>
  </joint>

  <joint name="target_joint" type="fixed">
    <parent link="world"/>
    <child link="target"/>
    <origin xyz="0.556680372621636 0 0.19728932188134524" rpy="0 0 0"/>
  </joint>

  <!-- Arm S (endoscope) mount -->
  <joint name="s_mount" type="fixed">
    <parent link="world"/>
    <child link="s_base_link"/>
    <origin xyz="-0.06765293130802247 0 0" rpy="0 0 0"/>
  </joint>

  <!-- J1: base rotation, +/-170 deg -->
  <joint name="s_joint_1" type="revolute">
    <parent link="s_base_link"/>
    <child link="s_J1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967059728" upper="2.967059728" velocity="3.926990817" effort="1"/>
  </joint>

  <!-- J2: shoulder, +/-120 deg; axis 345 mm above base -->
  <joint name="s_joint_2" type="revolute">
    <parent link="s_J1"/>
    <child link="s_J2"/>
    <origin xyz="0 0 0.345" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.094395102" velocity="2.617993878" effort="1"/>
  </joint>

  <!-- J3: elbow, -120/+151 deg (VS-050); upper arm 250 mm -->
  <joint name="s_joint_3" type="revolute">
    <parent link="s_J2"/>
    <child link="s_J3"/>
    <origin xyz="0 0 0.250" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.635447171" velocity="2.858325716" effort="1"/>
  </joint>

  <!-- J4: forearm roll, +/-270 deg; axis offset -10 mm in x, wrist centre 255 mm above elbow -->
  <joint name="s_joint_4" type="revolute">
    <parent link="s_J3"/>
    <child link="s_J4"/>
    <origin xyz="-0.010 0 0.255" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.712388980" upper="4.712388980" velocity="3.926990817" effort="1"/>
  </joint>

  <!-- J5: wrist pitch, +/-120 deg; at the wrist centre -->
  <joint name="s_joint_5" type="revolute">
    <parent link="s_J4"/>
    <child link="s_J5"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.094395102" velocity="3.021688534" effort="1"/>
  </joint>

  <!-- J6: flange roll, +/-360 deg; flange face 70 mm beyond the wrist centre -->
  <joint name="s_joint_6" type="revolute">
    <parent link="s_J5"/>
    <child link="s_J6"/>
    <origin xyz="0 0 0.070" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" velocity="6.283185307" effort="1"/>
  </joint>

  <!-- Mechanical interface (flange face centre); identical to the J6 frame in all sources -->
  <joint name="s_flange_joint" type="fixed">
    <parent link="s_J6"/>
    <child link="s_flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

    <!-- Arm A (instrument, +y side) mount -->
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
