<?xml version="1.0"?>
<robot name="seat0">
  <link name="base">
    <visual>
      <geometry>
        <mesh filename="seat0.iv"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="seat0.iv"/>
      </geometry>
    </collision>
  </link>
</robot>
