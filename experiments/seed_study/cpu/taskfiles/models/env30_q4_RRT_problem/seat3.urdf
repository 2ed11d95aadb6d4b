<?xml version="1.0"?>
<robot name="seat3">
  <link name="base">
    <visual>
      <geometry>
        <mesh filename="seat3.iv"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="seat3.iv"/>
      </geometry>
    </collision>
  </link>
</robot>
