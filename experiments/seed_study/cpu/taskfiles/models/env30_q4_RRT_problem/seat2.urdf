<?xml version="1.0"?>
<robot name="seat2">
  <link name="base">
    <visual>
      <geometry>
        <mesh filename="seat2.iv"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="seat2.iv"/>
      </geometry>
    </collision>
  </link>
</robot>
