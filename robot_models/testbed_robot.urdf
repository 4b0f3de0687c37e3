<?xml version="1.0"?>
<!--
  A 7-axis under-slung robot after the NIST SSM testbed (NISTIR 7851, section 2):
  a 6-axis industrial arm hanging from a carriage on an overhead linear rail.

  Frame of the root link rail_base = robot frame R: x along the rail, z up,
  origin at mid-rail on the floor. The rail beam itself belongs to workcell.sdf
  (centre at z = 3.0 m); the carriage runs just below it.

  Kinematics (all link frames are parallel to R at q = 0, when the arm hangs
  straight down):
    rail     prismatic +x        carriage at z = 2.75
    joint_1  revolute  -z        turret, 0.07 m below the carriage centre
    joint_2  revolute  +x        shoulder, 0.20 m out in +y, 0.30 m below joint_1
    joint_3  revolute  +x        elbow, upper arm 0.80 m
    joint_4  revolute  -z        forearm roll, 0.20 m past the elbow
    joint_5  revolute  +x        wrist pitch, forearm 0.60 m past joint_4
    joint_6  revolute  -z        tool roll, 0.10 m past the wrist
    tool     fixed               TCP 0.20 m past joint_6, z out of the flange
  Positive joint_2 swings the arm out towards +y.

  Units: m, kg, kg m^2, N, N m, m/s, rad/s. Geometry is primitives only.
-->
<robot name="testbed_robot" xmlns:drake="http://drake.mit.edu">

  <material name="rail_grey"><color rgba="0.55 0.57 0.60 1"/></material>
  <material name="carriage_grey"><color rgba="0.35 0.37 0.40 1"/></material>
  <material name="robot_orange"><color rgba="0.95 0.45 0.05 1"/></material>
  <material name="joint_black"><color rgba="0.15 0.15 0.15 1"/></material>
  <material name="gripper_silver"><color rgba="0.75 0.75 0.78 1"/></material>
  <material name="tube_blue"><color rgba="0.10 0.35 0.85 1"/></material>

  <!-- Root: the linear guides under the rail beam. Visual only. -->
  <link name="rail_base">
    <inertial>
      <origin xyz="0 0 2.84" rpy="0 0 0"/>
      <mass value="150"/>
      <inertia ixx="2.125" ixy="0" ixz="0" iyy="264.6" iyz="0" izz="266.5"/>
    </inertial>
    <visual name="guide_left">
      <origin xyz="0 0.15 2.84" rpy="0 0 0"/>
      <geometry><box size="4.6 0.04 0.02"/></geometry>
      <material name="rail_grey"/>
    </visual>
    <visual name="guide_right">
      <origin xyz="0 -0.15 2.84" rpy="0 0 0"/>
      <geometry><box size="4.6 0.04 0.02"/></geometry>
      <material name="rail_grey"/>
    </visual>
  </link>

  <joint name="rail" type="prismatic">
    <parent link="rail_base"/>
    <child link="carriage"/>
    <origin xyz="0 0 2.75" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.1" upper="2.1" velocity="2.0" effort="4000"/>
    <dynamics damping="50"/>
  </joint>

  <link name="carriage">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="80"/>
      <inertia ixx="1.797" ixy="0" ixz="0" iyy="1.481" iyz="0" izz="3.017"/>
    </inertial>
    <visual name="carriage_visual">
      <geometry><box size="0.45 0.5 0.14"/></geometry>
      <material name="carriage_grey"/>
    </visual>
    <collision name="carriage_collision">
      <geometry><box size="0.45 0.5 0.14"/></geometry>
    </collision>
  </link>

  <joint name="joint_1" type="revolute">
    <parent link="carriage"/>
    <child link="link_1"/>
    <origin xyz="0 0 -0.07" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-2.967" upper="2.967" velocity="2.3" effort="3000"/>
    <dynamics damping="10"/>
  </joint>

  <!-- Turret and shoulder housing. -->
  <link name="link_1">
    <inertial>
      <origin xyz="0 0.08 -0.18" rpy="0 0 0"/>
      <mass value="120"/>
      <inertia ixx="3.536" ixy="0" ixz="0" iyy="3.536" iyz="0" izz="3.872"/>
    </inertial>
    <visual name="turret_visual">
      <origin xyz="0 0 -0.075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.22" length="0.15"/></geometry>
      <material name="robot_orange"/>
    </visual>
    <collision name="turret_collision">
      <origin xyz="0 0 -0.075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.22" length="0.15"/></geometry>
    </collision>
    <visual name="shoulder_housing_visual">
      <origin xyz="0 0.15 -0.25" rpy="0 0 0"/>
      <geometry><box size="0.40 0.30 0.25"/></geometry>
      <material name="robot_orange"/>
    </visual>
    <collision name="shoulder_housing_collision">
      <origin xyz="0 0.15 -0.25" rpy="0 0 0"/>
      <geometry><box size="0.40 0.30 0.25"/></geometry>
    </collision>
  </link>

  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0 0.2 -0.3" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.0" upper="2.0" velocity="2.0" effort="4000"/>
    <dynamics damping="10"/>
  </joint>

  <!-- Upper arm, 0.80 m. -->
  <link name="link_2">
    <inertial>
      <origin xyz="0 0 -0.35" rpy="0 0 0"/>
      <mass value="60"/>
      <inertia ixx="4.388" ixy="0" ixz="0" iyy="4.338" iyz="0" izz="0.626"/>
    </inertial>
    <visual name="shoulder_hub_visual">
      <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.16" length="0.34"/></geometry>
      <material name="joint_black"/>
    </visual>
    <collision name="shoulder_hub_collision">
      <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.16" length="0.34"/></geometry>
    </collision>
    <visual name="upper_arm_visual">
      <origin xyz="0 0 -0.4" rpy="0 0 0"/>
      <geometry><box size="0.24 0.26 0.8"/></geometry>
      <material name="robot_orange"/>
    </visual>
    <collision name="upper_arm_collision">
      <origin xyz="0 0 -0.4" rpy="0 0 0"/>
      <geometry><box size="0.24 0.26 0.8"/></geometry>
    </collision>
  </link>

  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0 -0.8" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.6" upper="2.6" velocity="2.5" effort="2000"/>
    <dynamics damping="10"/>
  </joint>

  <!-- Elbow housing; its origin is the elbow point. -->
  <link name="link_3">
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="35"/>
      <inertia ixx="0.4912" ixy="0" ixz="0" iyy="0.525" iyz="0" izz="0.4912"/>
    </inertial>
    <visual name="elbow_hub_visual">
      <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.13" length="0.30"/></geometry>
      <material name="joint_black"/>
    </visual>
    <collision name="elbow_hub_collision">
      <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.13" length="0.30"/></geometry>
    </collision>
    <visual name="elbow_housing_visual">
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><box size="0.2 0.2 0.2"/></geometry>
      <material name="robot_orange"/>
    </visual>
    <collision name="elbow_housing_collision">
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><box size="0.2 0.2 0.2"/></geometry>
    </collision>
  </link>

  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0 0 -0.2" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-3.1" upper="3.1" velocity="3.0" effort="500"/>
    <dynamics damping="2"/>
  </joint>

  <!-- Forearm, 0.60 m past joint_4. -->
  <link name="link_4">
    <inertial>
      <origin xyz="0 0 -0.3" rpy="0 0 0"/>
      <mass value="20"/>
      <inertia ixx="0.6405" ixy="0" ixz="0" iyy="0.6405" iyz="0" izz="0.081"/>
    </inertial>
    <visual name="forearm_visual">
      <origin xyz="0 0 -0.3" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.6"/></geometry>
      <material name="robot_orange"/>
    </visual>
    <collision name="forearm_collision">
      <origin xyz="0 0 -0.3" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.6"/></geometry>
    </collision>
  </link>

  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0 0 -0.6" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.1" upper="2.1" velocity="3.5" effort="400"/>
    <dynamics damping="1"/>
  </joint>

  <!-- Wrist. -->
  <link name="link_5">
    <inertial>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <mass value="6"/>
      <inertia ixx="0.0147" ixy="0" ixz="0" iyy="0.02015" iyz="0" izz="0.02015"/>
    </inertial>
    <visual name="wrist_hub_visual">
      <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.07" length="0.16"/></geometry>
      <material name="joint_black"/>
    </visual>
    <collision name="wrist_hub_collision">
      <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.07" length="0.16"/></geometry>
    </collision>
    <visual name="wrist_stub_visual">
      <origin xyz="0 0 -0.085" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.03"/></geometry>
      <material name="robot_orange"/>
    </visual>
  </link>

  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0 0 -0.1" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-6.0" upper="6.0" velocity="4.0" effort="150"/>
    <dynamics damping="0.5"/>
  </joint>

  <!-- Tool flange. -->
  <link name="link_6">
    <inertial>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.001138" ixy="0" ixz="0" iyy="0.001138" iyz="0" izz="0.001875"/>
    </inertial>
    <visual name="flange_visual">
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.04"/></geometry>
      <material name="joint_black"/>
    </visual>
    <collision name="flange_collision">
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.04"/></geometry>
    </collision>
  </link>

  <joint name="tool_mount" type="fixed">
    <parent link="link_6"/>
    <child link="tool"/>
    <origin xyz="0 0 -0.2" rpy="3.141592653589793 0 0"/>
  </joint>

  <!--
    Gripper holding the vertical 10 cm calibration tube of section 3. Frame
    origin = TCP (between the fingertips), z out of the flange. The flange face
    is at tool z = -0.16. The tube reaches 0.20 m past the TCP; it is a
    collision geometry so that a simulated scanner sees it when the tool is
    lowered into the scan plane for calibration.
  -->
  <link name="tool">
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.03653" ixy="0" ixz="0" iyy="0.03653" iyz="0" izz="0.01307"/>
    </inertial>
    <visual name="palm_visual">
      <origin xyz="0 0 -0.12" rpy="0 0 0"/>
      <geometry><box size="0.14 0.14 0.08"/></geometry>
      <material name="gripper_silver"/>
    </visual>
    <collision name="palm_collision">
      <origin xyz="0 0 -0.12" rpy="0 0 0"/>
      <geometry><box size="0.14 0.14 0.08"/></geometry>
    </collision>
    <visual name="finger_left_visual">
      <origin xyz="0 0.06 -0.04" rpy="0 0 0"/>
      <geometry><box size="0.03 0.02 0.08"/></geometry>
      <material name="gripper_silver"/>
    </visual>
    <collision name="finger_left_collision">
      <origin xyz="0 0.06 -0.04" rpy="0 0 0"/>
      <geometry><box size="0.03 0.02 0.08"/></geometry>
    </collision>
    <visual name="finger_right_visual">
      <origin xyz="0 -0.06 -0.04" rpy="0 0 0"/>
      <geometry><box size="0.03 0.02 0.08"/></geometry>
      <material name="gripper_silver"/>
    </visual>
    <collision name="finger_right_collision">
      <origin xyz="0 -0.06 -0.04" rpy="0 0 0"/>
      <geometry><box size="0.03 0.02 0.08"/></geometry>
    </collision>
    <visual name="calibration_tube_visual">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.3"/></geometry>
      <material name="tube_blue"/>
    </visual>
    <collision name="calibration_tube_collision">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.3"/></geometry>
    </collision>
  </link>

  <!-- Points of the coarse four-point robot model of section 4. -->
  <frame name="elbow_point" link="link_3" xyz="0 0 0" rpy="0 0 0"/>
  <frame name="forearm_point" link="link_4" xyz="0 0 -0.3" rpy="0 0 0"/>

  <!-- One actuator per joint; Drake takes the effort limit from <limit effort>. -->
  <transmission name="rail_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="rail"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="rail_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="joint_1_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="joint_1_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="joint_2_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_2"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="joint_2_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="joint_3_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_3"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="joint_3_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="joint_4_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_4"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="joint_4_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="joint_5_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_5"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="joint_5_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="joint_6_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_6"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="joint_6_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>

  <!-- The SSM model ignores self-contact, so filter it out entirely. -->
  <drake:collision_filter_group name="robot_self">
    <drake:member link="carriage"/>
    <drake:member link="link_1"/>
    <drake:member link="link_2"/>
    <drake:member link="link_3"/>
    <drake:member link="link_4"/>
    <drake:member link="link_5"/>
    <drake:member link="link_6"/>
    <drake:member link="tool"/>
    <drake:ignored_collision_filter_group name="robot_self"/>
  </drake:collision_filter_group>
</robot>
