<?xml version="1.0"?>
<!--
  The seed paper's 2-link planar arm (section 4, eq. 46-51).
  It moves in the vertical x-z plane; gravity is -z; joint angles are measured from the
  horizontal (x axis), positive upwards, so G contains cos q. Both joint axes are -y.
  m1 = 2 kg, m2 = 0.85 kg, l1 = 0.35 m, l2 = 0.31 m, centre of mass at r_i = l_i/2,
  I_i = m_i l_i^2 / 4 about the centre of mass, about the joint axis (iyy).
  ixx and izz are those of a thin rod of radius 0.02 m (ixx) and of the same rod about z
  (izz = iyy), so the tensor is physically valid; neither enters the planar dynamics.
-->
<robot name="two_link">
  <material name="base_grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="link1_blue"><color rgba="0.20 0.45 0.80 1"/></material>
  <material name="link2_orange"><color rgba="0.95 0.55 0.15 1"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><box size="0.08 0.08 0.06"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="200" velocity="20"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.175 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <!-- iyy = izz = m1 l1^2 / 4 = 0.06125; ixx = m1 (0.02)^2 / 2 = 0.0004 -->
      <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.06125" iyz="0" izz="0.06125"/>
    </inertial>
    <visual>
      <origin xyz="0.175 0 0" rpy="0 0 0"/>
      <geometry><box size="0.35 0.03 0.03"/></geometry>
      <material name="link1_blue"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.025" length="0.045"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.35 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="200" velocity="20"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.155 0 0" rpy="0 0 0"/>
      <mass value="0.85"/>
      <!-- iyy = izz = m2 l2^2 / 4 = 0.02042125; ixx = m2 (0.02)^2 / 2 = 0.00017 -->
      <inertia ixx="0.00017" ixy="0" ixz="0" iyy="0.02042125" iyz="0" izz="0.02042125"/>
    </inertial>
    <visual>
      <origin xyz="0.155 0 0" rpy="0 0 0"/>
      <geometry><box size="0.31 0.025 0.025"/></geometry>
      <material name="link2_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.02" length="0.04"/></geometry>
      <material name="base_grey"/>
    </visual>
    <visual>
      <origin xyz="0.31 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.02"/></geometry>
      <material name="link2_orange"/>
    </visual>
  </link>
</robot>
