<?xml version="1.0"?>
<robot name="wall_north">
  <link name="base">
    <visual>
      <geometry>
        <mesh filename="wall_north.iv"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="wall_north.iv"/>
      </geometry>
    </collision>
  </link>
</robot>
