<?xml version="1.0"?>
<!--
  Universal Robots UR5 (CB3), 6-DoF, with a Robotiq-2F-85-like parallel gripper.
  Authored for space-rs from the figures in shared/robots/robot-params.md; no mesh files.

  Frames
    base          root, scene-aligned: z up. It is the frame the UR controller reports TCP poses in
                  (ROS ur_description `base`, the base of UR's standard DH table).
    base_link     ROS's old-style base_link: turned pi about z from `base`, shoulder above it.
    shoulder_link .. wrist_3_link   ur_description link frames (example-robot-data UR5 placements).
    tool0         the flange, z out of the tool plate (= standard-DH frame 6 exactly).
    gripper_hand  the gripper body, on tool0 (same axes).
    tcp           between the fingertips, 0.150 m along tool0's z.

  Kinematics: the UR5 standard DH table d1 = 0.089159, a2 = -0.425, a3 = -0.39225, d4 = 0.10915,
  d5 = 0.09465, d6 = 0.0823, with the joints placed as the example-robot-data UR5 URDF places them
  (the y offsets 0.13585 - 0.1197 + 0.093 add up to d4 = 0.10915; see robot-params.md).
  Limits, efforts and velocity limits: example-robot-data UR5 URDF.
  Masses: UR5 CB3 (3.7, 8.393, 2.275, 1.219, 1.219, 0.1879 kg); inertia tensors from the Menagerie
  UR5e table (which carries the CB3 masses), NOT the UR5 URDF's implausible wrist inertias. COMs
  from the same table, placed at the same fraction of each CB3 link as on the Menagerie links
  (forearm 0.196 -> a3/2 = 0.196125; wrist_1 at the wrist_2 axis, 0.127 -> 0.093; wrist_2 at the
  wrist_3 origin, 0.1 -> 0.09465; wrist_3 0.0771683 of a 0.1 flange offset -> 0.0635095 of 0.0823).
  base_link carries the table's 4 kg base (fixed: no effect on the arm's dynamics).
  Gripper (approximate, not from a published table): a Robotiq 2F-85-like parallel gripper,
  0.925 kg in all (body 0.885 kg, fingers 0.02 kg each), 85 mm stroke (fingers 0..0.0425 m each
  along the hand's +y / -y, the second mimicking the first), TCP 0.150 m past tool0.
  Collision shapes: coarse capsules / cylinders / boxes around each link.
-->
<robot name="ur5">
  <link name="base"/>
  <joint name="base_to_base_link" type="fixed">
    <parent link="base"/>
    <child link="base_link"/>
    <origin xyz="0 0 0" rpy="0 0 3.141592653589793"/>
  </joint>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.00443333" ixy="0" ixz="0" iyy="0.00443333" iyz="0" izz="0.0072"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.06"/></geometry>
    </collision>
  </link>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.089159" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.15"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.7"/>
      <inertia ixx="0.0102675" ixy="0" ixz="0" iyy="0.0102675" iyz="0" izz="0.00666"/>
    </inertial>
    <collision name="pan_housing">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
    </collision>
    <collision name="lift_housing">
      <origin xyz="0 0.068 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.136"/></geometry>
    </collision>
  </link>

  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0.13585 0" rpy="0 1.5707963267948966 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.15"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="0 0 0.2125" rpy="0 0 0"/>
      <mass value="8.393"/>
      <inertia ixx="0.133886" ixy="0" ixz="0" iyy="0.133886" iyz="0" izz="0.0151074"/>
    </inertial>
    <collision name="upper_arm_tube">
      <origin xyz="0 0 0.2125" rpy="0 0 0"/>
      <geometry><capsule radius="0.054" length="0.425"/></geometry>
    </collision>
    <collision name="elbow_housing">
      <origin xyz="0 -0.06 0.425" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.054" length="0.12"/></geometry>
    </collision>
  </link>

  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="0 -0.1197 0.425" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150" velocity="3.15"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <link name="forearm_link">
    <inertial>
      <origin xyz="0 0 0.196125" rpy="0 0 0"/>
      <mass value="2.275"/>
      <inertia ixx="0.0311796" ixy="0" ixz="0" iyy="0.0311796" iyz="0" izz="0.004095"/>
    </inertial>
    <collision name="forearm_tube">
      <origin xyz="0 0 0.196125" rpy="0 0 0"/>
      <geometry><capsule radius="0.045" length="0.39225"/></geometry>
    </collision>
  </link>

  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="0 0 0.39225" rpy="0 1.5707963267948966 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.2"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 0.093 0" rpy="0 0 0"/>
      <mass value="1.219"/>
      <inertia ixx="0.0025599" ixy="0" ixz="0" iyy="0.0025599" iyz="0" izz="0.0021942"/>
    </inertial>
    <collision>
      <origin xyz="0 0.0465 0" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.045" length="0.093"/></geometry>
    </collision>
  </link>

  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0.093 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.2"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0 0.09465" rpy="0 0 0"/>
      <mass value="1.219"/>
      <inertia ixx="0.0025599" ixy="0" ixz="0" iyy="0.0025599" iyz="0" izz="0.0021942"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.047325" rpy="0 0 0"/>
      <geometry><capsule radius="0.045" length="0.09465"/></geometry>
    </collision>
  </link>

  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.09465" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.2"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0.0635095 0" rpy="0 0 0"/>
      <mass value="0.1879"/>
      <inertia ixx="9.90863e-05" ixy="0" ixz="0" iyy="0.000132134" iyz="0" izz="9.90863e-05"/>
    </inertial>
    <collision>
      <origin xyz="0 0.0623 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.04"/></geometry>
    </collision>
  </link>

  <!-- Flange -->
  <joint name="wrist_3_link-tool0_fixed_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0.0823 0" rpy="-1.5707963267948966 0 0"/>
  </joint>
  <link name="tool0"/>

  <!-- Gripper: Robotiq-2F-85-like parallel gripper (approximate) -->
  <joint name="tool0_to_gripper_hand" type="fixed">
    <parent link="tool0"/>
    <child link="gripper_hand"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="gripper_hand">
    <inertial>
      <!-- solid cylinder r = 0.04 m, h = 0.1 m -->
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="0.885"/>
      <inertia ixx="0.0010915" ixy="0" ixz="0" iyy="0.0010915" iyz="0" izz="0.000708"/>
    </inertial>
    <collision name="coupling_and_body">
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.07"/></geometry>
    </collision>
    <collision name="linkage_housing">
      <origin xyz="0 0 0.0925" rpy="0 0 0"/>
      <geometry><box size="0.04 0.1 0.045"/></geometry>
    </collision>
  </link>

  <joint name="gripper_tcp_joint" type="fixed">
    <parent link="gripper_hand"/>
    <child link="tcp"/>
    <origin xyz="0 0 0.150" rpy="0 0 0"/>
  </joint>
  <link name="tcp"/>

  <joint name="gripper_finger_joint1" type="prismatic">
    <parent link="gripper_hand"/>
    <child link="gripper_leftfinger"/>
    <origin xyz="0 0 0.115" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.0425" effort="100" velocity="0.15"/>
    <dynamics damping="0.3" friction="0"/>
  </joint>
  <link name="gripper_leftfinger">
    <inertial>
      <origin xyz="0 0.004 0.0225" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="3.48e-06" ixy="0" ixz="0" iyy="4.18e-06" iyz="0" izz="9.1e-07"/>
    </inertial>
    <collision name="fingertip">
      <origin xyz="0 0.004 0.0225" rpy="0 0 0"/>
      <geometry><box size="0.022 0.008 0.045"/></geometry>
    </collision>
  </link>

  <joint name="gripper_finger_joint2" type="prismatic">
    <parent link="gripper_hand"/>
    <child link="gripper_rightfinger"/>
    <origin xyz="0 0 0.115" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.0425" effort="100" velocity="0.15"/>
    <mimic joint="gripper_finger_joint1" multiplier="1" offset="0"/>
    <dynamics damping="0.3" friction="0"/>
  </joint>
  <link name="gripper_rightfinger">
    <inertial>
      <origin xyz="0 -0.004 0.0225" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="3.48e-06" ixy="0" ixz="0" iyy="4.18e-06" iyz="0" izz="9.1e-07"/>
    </inertial>
    <collision name="fingertip">
      <origin xyz="0 -0.004 0.0225" rpy="0 0 0"/>
      <geometry><box size="0.022 0.008 0.045"/></geometry>
    </collision>
  </link>
</robot>
