<?xml version="1.0"?>
<robot name="seat4">
  <link name="base">
    <visual>
      <geometry>
        <mesh filename="seat4.iv"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="seat4.iv"/>
      </geometry>
    </collision>
  </link>
</robot>
