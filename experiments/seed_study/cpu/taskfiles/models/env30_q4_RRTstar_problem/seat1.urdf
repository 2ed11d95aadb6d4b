<?xml version="1.0"?>
<robot name="seat1">
  <link name="base">
    <visual>
      <geometry>
        <mesh filename="seat1.iv"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="seat1.iv"/>
      </geometry>
    </collision>
  </link>
</robot>
