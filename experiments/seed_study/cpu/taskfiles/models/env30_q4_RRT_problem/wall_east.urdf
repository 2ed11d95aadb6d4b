<?xml version="1.0"?>
<robot name="wall_east">
  <link name="base">
    <visual>
      <geometry>
        <mesh filename="wall_east.iv"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="wall_east.iv"/>
      </geometry>
    </collision>
  </link>
</robot>
