<?xml version="1.0"?>
<robot name="seat9">
  <link name="base">
    <visual>
      <geometry>
        <mesh filename="seat9.iv"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="seat9.iv"/>
      </geometry>
    </collision>
  </link>
</robot>
