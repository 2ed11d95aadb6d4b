<?xml version="1.0"?>
<robot name="seat5">
  <link name="base">
    <visual>
      <geometry>
        <mesh filename="seat5.iv"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="seat5.iv"/>
      </geometry>
    </collision>
  </link>
</robot>
