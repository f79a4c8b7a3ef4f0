<?xml version="1.0"?>
<!-- Test robot: a tree with a prismatic joint in the middle of a chain. base -> turn (revolute z)
     -> slide (prismatic along an unaligned axis, with a child) -> wrist (revolute y); a second
     branch from link1: side (revolute x). Non-trivial placements, off-axis centers of mass and
     full inertia tensors, so every entry of the recursion model is exercised. -->
<robot name="prismatic_tree">
  <link name="base"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.1 0.02 0.3" rpy="0.1 0.2 0.3"/>
      <mass value="2.0"/>
      <inertia ixx="0.05" ixy="0.001" ixz="-0.002" iyy="0.06" iyz="0.003" izz="0.02"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.25 -0.03 0.01" rpy="0 0.3 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0.001" iyy="0.04" iyz="0" izz="0.04"/>
    </inertial>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0.05 0.0 -0.12" rpy="0 0 0"/>
      <mass value="0.7"/>
      <inertia ixx="0.004" ixy="0.0002" ixz="0" iyy="0.005" iyz="0.0001" izz="0.002"/>
    </inertial>
  </link>
  <link name="link4">
    <inertial>
      <origin xyz="0 0.15 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.003"/>
    </inertial>
  </link>
  <joint name="turn" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.2" rpy="0 0 0.4"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="100" velocity="3"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.1 0 0.5" rpy="0.2 -0.1 0"/>
    <axis xyz="0.6 0 0.8"/>
    <limit lower="-0.2" upper="0.4" effort="200" velocity="1"/>
  </joint>
  <joint name="wrist" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.4 0 0" rpy="0 0 -0.3"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="50" velocity="4"/>
  </joint>
  <joint name="side" type="revolute">
    <parent link="link1"/>
    <child link="link4"/>
    <origin xyz="0 0.1 0.25" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.5" upper="1.5" effort="30" velocity="5"/>
  </joint>
</robot>
