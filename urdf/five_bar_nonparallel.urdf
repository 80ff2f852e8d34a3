<?xml version="1.0"?>
<!--
  A second closed-loop mechanism: the classic planar five-bar with a DISTAL closure joint.
  Two actuated proximal links (q1 at A1 = (-0.1, 0), q2 at A2 = (0.1, 0)) carry two passive
  distal links whose tips must meet at the end-effector C: a nonlinear closure (not a
  parallelogram), so the tangent map S(q) and the acceleration bias vary with the posture.
  Lengths: proximal 0.2 m, distal 0.25 m. At q = 0 the mechanism is assembled with
  C = (0, 0.3232) m in the "elbows out" mode (proximal links at 120 and 60 degrees).
  Horizontal (axes z, gravity -z); thin-rod inertias (Izz = m L^2 / 12).
-->
<robot name="five_bar_nonparallel">
  <material name="grey"><color rgba="0.35 0.35 0.38 1.0"/></material>
  <material name="red"><color rgba="0.85 0.15 0.15 1.0"/></material>
  <material name="blue"><color rgba="0.15 0.35 0.85 1.0"/></material>
  <material name="green"><color rgba="0.15 0.70 0.25 1.0"/></material>
  <material name="orange"><color rgba="0.95 0.60 0.10 1.0"/></material>
  <link name="base">
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="0.26 0.04 0.02"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="proximal1">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="0.00166667" iyz="0" izz="0.00166667"/>
    </inertial>
    <visual>
      <origin xyz="0.1 0 0.0" rpy="0 0 0"/>
      <geometry><box size="0.220 0.02 0.01"/></geometry>
      <material name="red"/>
    </visual>
  </link>
  <link name="proximal2">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="0.00166667" iyz="0" izz="0.00166667"/>
    </inertial>
    <visual>
      <origin xyz="0.1 0 0.0" rpy="0 0 0"/>
      <geometry><box size="0.220 0.02 0.01"/></geometry>
      <material name="blue"/>
    </visual>
  </link>
  <link name="distal1">
    <inertial>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="0.00208333" iyz="0" izz="0.00208333"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.270 0.02 0.01"/></geometry>
      <material name="green"/>
    </visual>
  </link>
  <link name="distal2">
    <inertial>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="0.00208333" iyz="0" izz="0.00208333"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0.03" rpy="0 0 0"/>
      <geometry><box size="0.270 0.02 0.01"/></geometry>
      <material name="orange"/>
    </visual>
  </link>
  <link name="C"/>
  <joint name="q1" type="revolute">
    <parent link="base"/>
    <child link="proximal1"/>
    <origin xyz="-0.1 0 0" rpy="0 0 2.094395102393"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="50" velocity="20"/>
    <dynamics damping="0.05" friction="0.0"/>
  </joint>
  <joint name="q2" type="revolute">
    <parent link="base"/>
    <child link="proximal2"/>
    <origin xyz="0.1 0 0" rpy="0 0 1.047197551197"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="50" velocity="20"/>
    <dynamics damping="0.05" friction="0.0"/>
  </joint>
  <joint name="q3" type="revolute">
    <parent link="proximal1"/>
    <child link="distal1"/>
    <origin xyz="0.2 0 0" rpy="0 0 -1.450893993600"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="50" velocity="20"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="q4" type="revolute">
    <parent link="proximal2"/>
    <child link="distal2"/>
    <origin xyz="0.2 0 0" rpy="0 0 1.450893993600"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="50" velocity="20"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="C_joint" type="fixed">
    <parent link="distal1"/>
    <child link="C"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
  </joint>
  <constraint name="closure_C" type="revolute">
    <parent link="distal1"/>
    <parent_origin xyz="0.25 0 0" rpy="0 0 0"/>
    <parent_axis xyz="0 0 1"/>
    <child link="distal2"/>
    <child_origin xyz="0.25 0 0" rpy="0 0 0"/>
    <child_axis xyz="0 0 1"/>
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
