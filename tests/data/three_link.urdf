<?xml version="1.0"?>
<!-- A small test arm: revolute, continuous and prismatic joints, a fixed tool and tip
     and collision geometry of every primitive kind (units m, kg, kg m^2). -->
<robot name="three_link">
  <link name="base">
    <collision><geometry><box size="0.2 0.2 0.1"/></geometry></collision>
  </link>
  <link name="upper">
    <inertial>
      <origin xyz="0 0 0.2" rpy="0.1 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.03" ixy="0.001" ixz="0" iyy="0.03" iyz="0" izz="0.004"/>
    </inertial>
    <collision><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.05" length="0.4"/></geometry></collision>
  </link>
  <link name="fore">
    <inertial>
      <origin xyz="0.15 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.002" ixy="0" ixz="0.0002" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <collision><origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.04" length="0.3"/></geometry></collision>
  </link>
  <link name="slider">
    <inertial>
      <origin xyz="0 0 0.02"/>
      <mass value="0.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0003"/>
    </inertial>
    <collision><geometry><sphere radius="0.04"/></geometry></collision>
  </link>
  <link name="tool">
    <inertial>
      <origin xyz="0 0.01 0.03"/>
      <mass value="0.3"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0001"/>
    </inertial>
    <collision><origin xyz="0 0 0.03"/><geometry><box size="0.03 0.03 0.06"/></geometry></collision>
  </link>
  <link name="tip"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1" rpy="0 0 0.3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" velocity="2.0" effort="40"/>
  </joint>
  <joint name="elbow" type="continuous">
    <parent link="upper"/><child link="fore"/>
    <origin xyz="0 0 0.4" rpy="0.2 -0.1 0"/>
    <axis xyz="0 1 0"/>
    <limit velocity="3.0" effort="20"/>
  </joint>
  <joint name="extend" type="prismatic">
    <parent link="fore"/><child link="slider"/>
    <origin xyz="0.3 0 0" rpy="0 1.5707963267948966 0"/>
    <axis xyz="0.6 0 0.8"/>
    <limit lower="-0.05" upper="0.1" velocity="0.5" effort="50"/>
  </joint>
  <joint name="tool_mount" type="fixed">
    <parent link="slider"/><child link="tool"/>
    <origin xyz="0 0 0.04" rpy="0.3 0.2 0.1"/>
  </joint>
  <joint name="tip_mount" type="fixed">
    <parent link="tool"/><child link="tip"/>
    <origin xyz="0 0 0.06"/>
  </joint>
</robot>
