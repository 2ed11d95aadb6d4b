<?xml version="1.0"?>
<robot name="seat7">
  <link name="base">
    <visual>
      <geometry>
        <mesh filename="seat7.iv"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="seat7.iv"/>
      </geometry>
    </collision>
  </link>
</robot>
