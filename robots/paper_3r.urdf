<?xml version="1.0"?>
<!-- The 3R anthropomorphic arm of the paper's Section 4 (see robots/README.md).
     Base frame at the shoulder, z up. Joint 1 about +z; joints 2 and 3 about -y so that a
     positive angle raises the link; theta2 is the elevation of link 2. Links 2 and 3 are thin
     (zero axial inertia) with their COM on the link axis, which makes the dynamics exactly
     linear in the paper's six parameters. -->
<robot name="paper_3r">
  <link name="base_link"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="200" velocity="10"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.075" ixy="0" ixz="0" iyy="0.075" iyz="0" izz="0.15"/>
    </inertial>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="200" velocity="10"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.24 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>
    </inertial>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.26 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="200" velocity="10"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.20 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/>
    </inertial>
  </link>

  <joint name="target_joint" type="fixed">
    <parent link="link3"/>
    <child link="target"/>
    <origin xyz="0.26 0 0" rpy="0 0 0"/>
  </joint>
  <link name="target"/>
</robot>
