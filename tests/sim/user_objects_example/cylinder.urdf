<?xml version="1.0"?>
<!-- A can lying on its side: the first link's visual mesh, turned 90 deg about x. -->
<robot name="lying_can">
  <link name="body">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="0.12"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><mesh filename="cylinder.obj" scale="1 1 1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><mesh filename="cylinder.obj" scale="1 1 1"/></geometry>
    </collision>
  </link>
</robot>
