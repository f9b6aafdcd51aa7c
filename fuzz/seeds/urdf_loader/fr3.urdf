<?xml version="1.0"?>
<!--
  Franka Research 3 (FR3), 7-DoF, with a Franka-Hand-like parallel gripper.
  Authored for space-rs from the figures in shared/robots/robot-params.md; no mesh files.

  Frames
    base          root, scene-aligned: z up, x forward (towards the workspace). Identical to fr3_link0.
    fr3_link0..7  Franka's link frames; each joint sits at its child link's frame origin, so the
                  joint frames are those of Franka's published Craig (modified) DH table.
    fr3_link8     the flange, 0.107 m along link7's z past joint 7 (franka_description joint8).
    fr3_hand      the hand, on the flange, turned -pi/4 about z as Franka mounts it.
    tcp           between the fingertips, 0.1034 m along the hand's z past the flange (Franka's
                  default hand TCP), same orientation as fr3_hand.

  Kinematics, limits, efforts: MuJoCo Menagerie franka_fr3 (= franka_description kinematics.yaml /
  joint_limits.yaml); velocity limits from franka_description. Angles pi/2 written in full precision.
  Link masses, COMs and inertia tensors (about the COM, link axes): Menagerie MJCF, which agrees with
  franka_description inertials.yaml to <5e-6 kg. fr3_link0 is fixed and massless (as in the MJCF).
  Joint <dynamics>: the Menagerie's identified damping (N m s/rad) and frictionloss (N m, as
  `friction`). The Menagerie's rotor armature (0.195 on joints 1-4, 0.074 on joints 5-7, kg m^2) has
  no URDF element; it is not in this file.
  Gripper: hand 0.73 kg, two fingers 0.015 kg each (franka_ros inertials), finger joints 0..0.04 m
  each along the hand's +y / -y, the second mimicking the first (franka_description franka_hand).
  Collision shapes: Franka's coarse self-collision capsules (franka_description `*_sc` links; the
  capsule `length` is that of the cylinder between the two cap centres), boxes for hand and fingers.
-->
<robot name="fr3">
  <link name="base"/>
  <joint name="base_to_fr3_link0" type="fixed">
    <parent link="base"/>
    <child link="fr3_link0"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="fr3_link0">
    <collision name="fr3_link0_cable_box">
      <origin xyz="-0.075 0 0.06" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.06" length="0.03"/></geometry>
    </collision>
  </link>

  <joint name="fr3_joint1" type="revolute">
    <parent link="fr3_link0"/>
    <child link="fr3_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.7437" upper="2.7437" effort="87" velocity="2.62"/>
    <dynamics damping="0.21" friction="1.137"/>
  </joint>
  <link name="fr3_link1">
    <inertial>
      <origin xyz="4.128e-07 -0.0181251 -0.0386036" rpy="0 0 0"/>
      <mass value="2.92747"/>
      <inertia ixx="0.0239273" ixy="1.33173e-05" ixz="-0.000114051" iyy="0.0224821" iyz="-0.00199503" izz="0.0063501"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.1915" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.283"/></geometry>
    </collision>
  </link>

  <joint name="fr3_joint2" type="revolute">
    <parent link="fr3_link1"/>
    <child link="fr3_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7837" upper="1.7837" effort="87" velocity="2.62"/>
    <dynamics damping="0.21" friction="1.137"/>
  </joint>
  <link name="fr3_link2">
    <inertial>
      <origin xyz="0.00318289 -0.0743222 0.00881461" rpy="0 0 0"/>
      <mass value="2.93554"/>
      <inertia ixx="0.0419389" ixy="0.000202601" ixz="0.00407778" iyy="0.0251452" iyz="-0.00422523" izz="0.0617021"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.12"/></geometry>
    </collision>
  </link>

  <joint name="fr3_joint3" type="revolute">
    <parent link="fr3_link2"/>
    <child link="fr3_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9007" upper="2.9007" effort="87" velocity="2.62"/>
    <dynamics damping="0.21" friction="1.137"/>
  </joint>
  <link name="fr3_link3">
    <inertial>
      <origin xyz="0.0407016 -0.00482006 -0.0289731" rpy="0 0 0"/>
      <mass value="2.2449"/>
      <inertia ixx="0.0241014" ixy="0.00240468" ixz="-0.00285627" iyy="0.0197405" iyz="-0.00210421" izz="0.0190445"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.145" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.15"/></geometry>
    </collision>
  </link>

  <joint name="fr3_joint4" type="revolute">
    <parent link="fr3_link3"/>
    <child link="fr3_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0421" upper="-0.1518" effort="87" velocity="2.62"/>
    <dynamics damping="0.21" friction="1.137"/>
  </joint>
  <link name="fr3_link4">
    <inertial>
      <origin xyz="-0.0459101 0.0630493 -0.00851879" rpy="0 0 0"/>
      <mass value="2.6156"/>
      <inertia ixx="0.03453" ixy="0.0132255" ixz="0.0101514" iyy="0.0288817" iyz="-0.000976307" izz="0.0412547"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.12"/></geometry>
    </collision>
  </link>

  <joint name="fr3_joint5" type="revolute">
    <parent link="fr3_link4"/>
    <child link="fr3_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8065" upper="2.8065" effort="12" velocity="5.26"/>
    <dynamics damping="0.21" friction="0.763"/>
  </joint>
  <link name="fr3_link5">
    <inertial>
      <origin xyz="-0.00160396 0.0292536 -0.0972966" rpy="0 0 0"/>
      <mass value="2.32712"/>
      <inertia ixx="0.0516103" ixy="-0.00571518" ixz="-0.00356732" iyy="0.0478773" iyz="0.010674" izz="0.0164237"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.26" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.10"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.08 -0.13" rpy="0 0 0"/>
      <geometry><capsule radius="0.025" length="0.14"/></geometry>
    </collision>
  </link>

  <joint name="fr3_joint6" type="revolute">
    <parent link="fr3_link5"/>
    <child link="fr3_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.5445" upper="4.5169" effort="12" velocity="4.18"/>
    <dynamics damping="0.21" friction="0.44"/>
  </joint>
  <link name="fr3_link6">
    <inertial>
      <origin xyz="0.0597131 -0.0410295 -0.0101693" rpy="0 0 0"/>
      <mass value="1.81704"/>
      <inertia ixx="0.00541232" ixy="0.00619345" ixz="0.00142192" iyy="0.0140583" iyz="-0.00131407" izz="0.0160808"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><capsule radius="0.05" length="0.08"/></geometry>
    </collision>
  </link>

  <joint name="fr3_joint7" type="revolute">
    <parent link="fr3_link6"/>
    <child link="fr3_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0159" upper="3.0159" effort="12" velocity="5.26"/>
    <dynamics damping="0.21" friction="0.248"/>
  </joint>
  <link name="fr3_link7">
    <inertial>
      <origin xyz="0.00452258 0.00862619 -0.0161633" rpy="0 0 0"/>
      <mass value="0.627143"/>
      <inertia ixx="0.000210924" ixy="-2.4333e-05" ixz="4.56448e-05" iyy="0.000177186" iyz="8.74408e-05" izz="5.9932e-05"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><capsule radius="0.04" length="0.14"/></geometry>
    </collision>
    <!-- Franka's second link7 capsule (x direction in a frame turned pi/4 about z) -->
    <collision>
      <origin xyz="0.0424264 0.0424264 0.082" rpy="0 1.5707963267948966 0.7853981633974483"/>
      <geometry><capsule radius="0.03" length="0.01"/></geometry>
    </collision>
  </link>

  <!-- Flange -->
  <joint name="fr3_joint8" type="fixed">
    <parent link="fr3_link7"/>
    <child link="fr3_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
  <link name="fr3_link8"/>

  <!-- Gripper: Franka-Hand-like parallel gripper -->
  <joint name="fr3_hand_joint" type="fixed">
    <parent link="fr3_link8"/>
    <child link="fr3_hand"/>
    <origin xyz="0 0 0" rpy="0 0 -0.7853981633974483"/>
  </joint>
  <link name="fr3_hand">
    <inertial>
      <origin xyz="-0.01 0 0.03" rpy="0 0 0"/>
      <mass value="0.73"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.0025" iyz="0" izz="0.0017"/>
    </inertial>
    <collision name="fr3_hand_body">
      <origin xyz="0 0 0.029" rpy="0 0 0"/>
      <geometry><box size="0.065 0.204 0.058"/></geometry>
    </collision>
  </link>

  <joint name="fr3_hand_tcp_joint" type="fixed">
    <parent link="fr3_hand"/>
    <child link="tcp"/>
    <origin xyz="0 0 0.1034" rpy="0 0 0"/>
  </joint>
  <link name="tcp"/>

  <joint name="fr3_finger_joint1" type="prismatic">
    <parent link="fr3_hand"/>
    <child link="fr3_leftfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.04" effort="100" velocity="0.2"/>
    <dynamics damping="0.3" friction="0"/>
  </joint>
  <link name="fr3_leftfinger">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.015"/>
      <inertia ixx="2.375e-06" ixy="0" ixz="0" iyy="2.375e-06" iyz="0" izz="7.5e-07"/>
    </inertial>
    <collision name="screw_mount">
      <origin xyz="0 0.0185 0.011" rpy="0 0 0"/>
      <geometry><box size="0.022 0.015 0.020"/></geometry>
    </collision>
    <collision name="carriage_sledge">
      <origin xyz="0 0.0068 0.0022" rpy="0 0 0"/>
      <geometry><box size="0.022 0.0088 0.0038"/></geometry>
    </collision>
    <collision name="diagonal_finger">
      <origin xyz="0 0.0159 0.02835" rpy="0.5235987755982988 0 0"/>
      <geometry><box size="0.0175 0.007 0.0235"/></geometry>
    </collision>
    <collision name="fingertip">
      <origin xyz="0 0.00758 0.04525" rpy="0 0 0"/>
      <geometry><box size="0.0175 0.0152 0.0185"/></geometry>
    </collision>
  </link>

  <joint name="fr3_finger_joint2" type="prismatic">
    <parent link="fr3_hand"/>
    <child link="fr3_rightfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.04" effort="100" velocity="0.2"/>
    <mimic joint="fr3_finger_joint1" multiplier="1" offset="0"/>
    <dynamics damping="0.3" friction="0"/>
  </joint>
  <link name="fr3_rightfinger">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.015"/>
      <inertia ixx="2.375e-06" ixy="0" ixz="0" iyy="2.375e-06" iyz="0" izz="7.5e-07"/>
    </inertial>
    <collision name="screw_mount">
      <origin xyz="0 -0.0185 0.011" rpy="0 0 0"/>
      <geometry><box size="0.022 0.015 0.020"/></geometry>
    </collision>
    <collision name="carriage_sledge">
      <origin xyz="0 -0.0068 0.0022" rpy="0 0 0"/>
      <geometry><box size="0.022 0.0088 0.0038"/></geometry>
    </collision>
    <collision name="diagonal_finger">
      <origin xyz="0 -0.0159 0.02835" rpy="-0.5235987755982988 0 0"/>
      <geometry><box size="0.0175 0.007 0.0235"/></geometry>
    </collision>
    <collision name="fingertip">
      <origin xyz="0 -0.00758 0.04525" rpy="0 0 0"/>
      <geometry><box size="0.0175 0.0152 0.0185"/></geometry>
    </collision>
  </link>
</robot>
