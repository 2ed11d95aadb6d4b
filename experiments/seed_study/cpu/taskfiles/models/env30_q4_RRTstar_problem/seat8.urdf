<?xml version="1.0"?>
<robot name="seat8">
  <link name="base">
    <visual>
      <geometry>
        <mesh filename="seat8.iv"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="seat8.iv"/>
      </geometry>
    </collision>
  </link>
</robot>
