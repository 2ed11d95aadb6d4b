<?xml version="1.0"?>
<robot name="cleaner">
  <link name="base">
    <visual>
      <geometry>
        <mesh filename="cleaner.iv"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="cleaner.iv"/>
      </geometry>
    </collision>
  </link>
</robot>
