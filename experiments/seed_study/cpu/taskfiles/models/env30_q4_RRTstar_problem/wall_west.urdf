<?xml version="1.0"?>
<robot name="wall_west">
  <link name="base">
    <visual>
      <geometry>
        <mesh filename="wall_west.iv"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="wall_west.iv"/>
      </geometry>
    </collision>
  </link>
</robot>
