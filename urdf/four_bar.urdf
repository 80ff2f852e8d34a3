<?xml version="1.0"?>
<!--
  A planar four-bar (crank-rocker, Grashof) in a vertical plane, one actuated joint: ground
  A = (0, 0) to D = (0.3, 0) in the x-z plane, crank AB = 0.1 m (actuated, q1), coupler BC = 0.28 m
  and rocker DC = 0.22 m (passive), joint axes along y, gravity -z. The coupler's tip and the
  rocker's tip meet at C, one revolute <constraint>. At q1 = 0 the crank points up (+z) and the
  mechanism is assembled with C = (0.2551, 0.2154) m (the open branch). The crank turns
  fully; the transmission angle varies, so the passive Jacobian's conditioning varies with q1.
  Rod masses 1.0, 2.0, 1.5 kg, thin-rod inertias.
-->
<robot name="four_bar">
  <material name="grey"><color rgba="0.35 0.35 0.38 1.0"/></material>
  <material name="red"><color rgba="0.85 0.15 0.15 1.0"/></material>
  <material name="blue"><color rgba="0.15 0.35 0.85 1.0"/></material>
  <material name="green"><color rgba="0.15 0.70 0.25 1.0"/></material>
  <material name="orange"><color rgba="0.95 0.60 0.10 1.0"/></material>
  <link name="base">
    <visual>
      <origin xyz="0.15 0 -0.03" rpy="0 0 0"/>
      <geometry><box size="0.36 0.05 0.03"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="crank">
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.00083333333" iyz="0" izz="0.00083333333"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0.0 0" rpy="0 0 0"/>
      <geometry><box size="0.13 0.02 0.03"/></geometry>
      <material name="red"/>
    </visual>
  </link>
  <link name="coupler">
    <inertial>
      <origin xyz="0.14 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.013066667" iyz="0" izz="0.013066667"/>
    </inertial>
    <visual>
      <origin xyz="0.14 0.03 0" rpy="0 0 0"/>
      <geometry><box size="0.31 0.02 0.03"/></geometry>
      <material name="green"/>
    </visual>
  </link>
  <link name="rocker">
    <inertial>
      <origin xyz="0.11 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.00015" ixy="0" ixz="0" iyy="0.00605" iyz="0" izz="0.00605"/>
    </inertial>
    <visual>
      <origin xyz="0.11 -0.03 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.02 0.03"/></geometry>
      <material name="blue"/>
    </visual>
  </link>
  <link name="C"/>
  <joint name="q1" type="revolute">
    <parent link="base"/>
    <child link="crank"/>
    <origin xyz="0 0 0" rpy="0 -1.570796326795 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14" upper="3.14" effort="500" velocity="20"/>
    <dynamics damping="0.05" friction="0.0"/>
  </joint>
  <joint name="q2" type="revolute">
    <parent link="crank"/>
    <child link="coupler"/>
    <origin xyz="0.1 0 0" rpy="0 1.146091138180 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14" upper="3.14" effort="500" velocity="20"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="q3" type="revolute">
    <parent link="base"/>
    <child link="rocker"/>
    <origin xyz="0.3 0 0" rpy="0 -1.776215832198 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14" upper="3.14" effort="500" velocity="20"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="C_joint" type="fixed">
    <parent link="coupler"/>
    <child link="C"/>
    <origin xyz="0.28 0 0" rpy="0 0 0"/>
  </joint>
  <constraint name="closure_C" type="revolute">
    <parent link="coupler"/>
    <parent_origin xyz="0.28 0 0" rpy="0 0 0"/>
    <parent_axis xyz="0 1 0"/>
    <child link="rocker"/>
    <child_origin xyz="0.22 0 0" rpy="0 0 0"/>
    <child_axis xyz="0 1 0"/>
  </constraint>
  <transmission name="q1_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="q1"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="q1_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
