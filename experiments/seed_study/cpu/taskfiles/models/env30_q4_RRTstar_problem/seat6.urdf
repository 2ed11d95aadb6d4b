<?xml version="1.0"?>
<robot name="seat6">
  <link name="base">
    <visual>
      <geometry>
        <mesh filename="seat6.iv"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="seat6.iv"/>
      </geometry>
    </collision>
  </link>
</robot>
