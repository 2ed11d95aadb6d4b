<?xml version="1.0"?>
<robot name="wall_south">
  <link name="base">
    <visual>
      <geometry>
        <mesh filename="wall_south.iv"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="wall_south.iv"/>
      </geometry>
    </collision>
  </link>
</robot>
