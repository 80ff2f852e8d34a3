<?xml version="1.0"?>
<!--
  A heavy planar five-bar in a vertical plane, made to test the closed-chain model on
  proportions nobody tuned clic for (like a third-party export): proximal and distal rods of
  0.46 m, 30 kg and 25 kg, base joints A1 = (-0.15, 0) and A2 = (0.15, 0) in the x-z plane, joint
  axes along y, gravity -z in the plane of motion. The distal rods meet at C, written as one
  revolute <constraint> (a nonlinear closure). At q = 0 the mechanism is assembled "elbows out"
  (proximal rods at 120 and 60 degrees from x), C = (0, 0.6576) m; near the edges of its workspace
  (distal rods aligned with each other or with a proximal rod) the passive closure Jacobian
  becomes ill-conditioned. Thin-rod inertias (I = m L^2 / 12 about the centre).
-->
<robot name="five_bar_heavy">
  <material name="grey"><color rgba="0.35 0.35 0.38 1.0"/></material>
  <material name="red"><color rgba="0.85 0.15 0.15 1.0"/></material>
  <material name="blue"><color rgba="0.15 0.35 0.85 1.0"/></material>
  <material name="green"><color rgba="0.15 0.70 0.25 1.0"/></material>
  <material name="orange"><color rgba="0.95 0.60 0.10 1.0"/></material>
  <link name="base">
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><box size="0.38 0.05 0.04"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="proximal1">
    <inertial>
      <origin xyz="0.23 0 0" rpy="0 0 0"/>
      <mass value="30.0"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.529" iyz="0" izz="0.529"/>
    </inertial>
    <visual>
      <origin xyz="0.23 0.0 0" rpy="0 0 0"/>
      <geometry><box size="0.49 0.02 0.03"/></geometry>
      <material name="red"/>
    </visual>
  </link>
  <link name="proximal2">
    <inertial>
      <origin xyz="0.23 0 0" rpy="0 0 0"/>
      <mass value="30.0"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.529" iyz="0" izz="0.529"/>
    </inertial>
    <visual>
      <origin xyz="0.23 0.0 0" rpy="0 0 0"/>
      <geometry><box size="0.49 0.02 0.03"/></geometry>
      <material name="blue"/>
    </visual>
  </link>
  <link name="distal1">
    <inertial>
      <origin xyz="0.23 0 0" rpy="0 0 0"/>
      <mass value="25.0"/>
      <inertia ixx="0.0025" ixy="0" ixz="0" iyy="0.44083333" iyz="0" izz="0.44083333"/>
    </inertial>
    <visual>
      <origin xyz="0.23 0.03 0" rpy="0 0 0"/>
      <geometry><box size="0.49 0.02 0.03"/></geometry>
      <material name="green"/>
    </visual>
  </link>
  <link name="distal2">
    <inertial>
      <origin xyz="0.23 0 0" rpy="0 0 0"/>
      <mass value="25.0"/>
      <inertia ixx="0.0025" ixy="0" ixz="0" iyy="0.44083333" iyz="0" izz="0.44083333"/>
    </inertial>
    <visual>
      <origin xyz="0.23 -0.03 0" rpy="0 0 0"/>
      <geometry><box size="0.49 0.02 0.03"/></geometry>
      <material name="orange"/>
    </visual>
  </link>
  <link name="C"/>
  <joint name="q1" type="revolute">
    <parent link="base"/>
    <child link="proximal1"/>
    <origin xyz="-0.15 0 0" rpy="0 -2.094395102393 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14" upper="3.14" effort="500" velocity="20"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <joint name="q2" type="revolute">
    <parent link="base"/>
    <child link="proximal2"/>
    <origin xyz="0.15 0 0" rpy="0 -1.047197551197 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14" upper="3.14" effort="500" velocity="20"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <joint name="q3" type="revolute">
    <parent link="proximal1"/>
    <child link="distal1"/>
    <origin xyz="0.46 0 0" rpy="0 1.495727049558 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14" upper="3.14" effort="500" velocity="20"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="q4" type="revolute">
    <parent link="proximal2"/>
    <child link="distal2"/>
    <origin xyz="0.46 0 0" rpy="0 -1.495727049558 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14" upper="3.14" effort="500" velocity="20"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="C_joint" type="fixed">
    <parent link="distal1"/>
    <child link="C"/>
    <origin xyz="0.46 0 0" rpy="0 0 0"/>
  </joint>
  <constraint name="closure_C" type="revolute">
    <parent link="distal1"/>
    <parent_origin xyz="0.46 0 0" rpy="0 0 0"/>
    <parent_axis xyz="0 1 0"/>
    <child link="distal2"/>
    <child_origin xyz="0.46 0 0" rpy="0 0 0"/>
    <child_axis xyz="0 1 0"/>
  </constraint>
  <transmission name="q1_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="q1"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="q1_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="q2_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="q2"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="q2_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
