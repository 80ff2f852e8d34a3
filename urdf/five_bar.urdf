<?xml version="1.0"?>
<!--
  The five-bar parallel robot of the seed paper (section 4, Figure 1) as an open kinematic tree
  plus one loop-closure constraint. Horizontal robot: every joint axis is z and gravity is -z,
  so G(q) = 0 as in the paper.

  Numbers (paper, section 4):
    l1 = 0.3, l2 = l4 = 0.6, l3 = 0.75 [m]; lc1 = 0.15, lc2 = lc4 = 0.3, lc3 = 0.375 [m]
    m1 = 0.75, m2 = m4 = 1.5, m3 = 2.25 [kg]; I1 = 0.15, I2 = I4 = 0.3, I3 = 0.45 [kg m^2]
    kv1 = kv2 = 0.6 [N m s]
  Topology (DESIGN.md section 2):
    q1 : base -> link1 at O (actuated)      q2 : base -> link2 at O (actuated)
    q4 : link1 -> link4 at A (x = l1 on link1, passive); absolute angle q2 on the parallelogram
    q3 : link2 -> link3 at B (x = l2 on link2, passive); absolute angle q1 on the parallelogram
    closure: x = l1 on link3 coincides with x = l4 on link4 (revolute about z)
    P : the interaction point, end of link3 (x = l3)
  Inertias are about the COM. Each link is a thin rod along x, so Ixx ~ 0 and Iyy = Izz = I_k,
  which satisfies the triangle inequalities (Ixx + Iyy >= Izz, ...). Visual boxes sit at
  different heights so that the crossing links do not overlap on screen.
-->
<robot name="five_bar">
  <material name="base_grey"><color rgba="0.35 0.35 0.38 1.0"/></material>
  <material name="link1_red"><color rgba="0.85 0.15 0.15 1.0"/></material>
  <material name="link2_blue"><color rgba="0.15 0.35 0.85 1.0"/></material>
  <material name="link3_green"><color rgba="0.15 0.70 0.25 1.0"/></material>
  <material name="link4_orange"><color rgba="0.95 0.60 0.10 1.0"/></material>

  <link name="base">
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.04"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <link name="link1">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="0.75"/>
      <inertia ixx="0.0" ixy="0" ixz="0" iyy="0.15" iyz="0" izz="0.15"/>
    </inertial>
    <visual>
      <origin xyz="0.15 0 0.00" rpy="0 0 0"/>
      <geometry><box size="0.33 0.03 0.015"/></geometry>
      <material name="link1_red"/>
    </visual>
  </link>

  <link name="link2">
    <inertial>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.0" ixy="0" ixz="0" iyy="0.3" iyz="0" izz="0.3"/>
    </inertial>
    <visual>
      <origin xyz="0.3 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.63 0.03 0.015"/></geometry>
      <material name="link2_blue"/>
    </visual>
  </link>

  <link name="link3">
    <inertial>
      <origin xyz="0.375 0 0" rpy="0 0 0"/>
      <mass value="2.25"/>
      <inertia ixx="0.0" ixy="0" ixz="0" iyy="0.45" iyz="0" izz="0.45"/>
    </inertial>
    <visual>
      <origin xyz="0.375 0 0.04" rpy="0 0 0"/>
      <geometry><box size="0.78 0.03 0.015"/></geometry>
      <material name="link3_green"/>
    </visual>
  </link>

  <link name="link4">
    <inertial>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.0" ixy="0" ixz="0" iyy="0.3" iyz="0" izz="0.3"/>
    </inertial>
    <visual>
      <origin xyz="0.3 0 0.06" rpy="0 0 0"/>
      <geometry><box size="0.63 0.03 0.015"/></geometry>
      <material name="link4_orange"/>
    </visual>
  </link>

  <link name="P"/>

  <joint name="q1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="100" velocity="20"/>
    <dynamics damping="0.6" friction="0.0"/>
  </joint>

  <joint name="q2" type="revolute">
    <parent link="base"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="100" velocity="20"/>
    <dynamics damping="0.6" friction="0.0"/>
  </joint>

  <joint name="q4" type="revolute">
    <parent link="link1"/>
    <child link="link4"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="0" velocity="20"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>

  <joint name="q3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.6 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="0" velocity="20"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>

  <joint name="P_joint" type="fixed">
    <parent link="link3"/>
    <child link="P"/>
    <origin xyz="0.75 0 0" rpy="0 0 0"/>
  </joint>

  <!-- Loop closure, in the form proposed upstream for URDF (ros/urdfdom PR 264,
       urdfdom_headers PR 108): a revolute cut joint about z between the point x = l1 of link3
       and the point x = l4 of link4. urdfdom ignores this element; clic reads it. -->
  <constraint name="closure_C" type="revolute">
    <parent link="link3"/>
    <parent_origin xyz="0.3 0 0" rpy="0 0 0"/>
    <parent_axis xyz="0 0 1"/>
    <child link="link4"/>
    <child_origin xyz="0.6 0 0" rpy="0 0 0"/>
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
