<?xml version="1.0"?>
<!-- snake: a 16-link snake arm (32 revolute joints), written by
     scripts/make_snake.py. Links of 0.1 m joined by two-axis (universal)
     joints: at every node a yaw joint about the local z axis and, at the same
     point, a pitch joint about the new local y axis, both +-75 deg; the tool frame
     ends the last link with its x axis along it. The chain is fixed to a mount at
     (0.2, 0.0, 0.6), heading +x, 0.4 m before the bundled pipes' mouth at
     (0.6, 0, 0.6): no insertion (prismatic) axis, the snake enters by uncoiling the
     1.6 m of body it holds outside. eq. (3) in the 0.25 m pipes:
     d_r / (2 a) > 1, so psi_max = 90 deg; in the 0.15 m pipe psi_max = 48.6 deg. -->
<robot name="snake">
  <link name="base_link"/>
  <link name="mount"/>
  <link name="link1_yaw"/>
  <link name="link1"/>
  <link name="link2_yaw"/>
  <link name="link2"/>
  <link name="link3_yaw"/>
  <link name="link3"/>
  <link name="link4_yaw"/>
  <link name="link4"/>
  <link name="link5_yaw"/>
  <link name="link5"/>
  <link name="link6_yaw"/>
  <link name="link6"/>
  <link name="link7_yaw"/>
  <link name="link7"/>
  <link name="link8_yaw"/>
  <link name="link8"/>
  <link name="link9_yaw"/>
  <link name="link9"/>
  <link name="link10_yaw"/>
  <link name="link10"/>
  <link name="link11_yaw"/>
  <link name="link11"/>
  <link name="link12_yaw"/>
  <link name="link12"/>
  <link name="link13_yaw"/>
  <link name="link13"/>
  <link name="link14_yaw"/>
  <link name="link14"/>
  <link name="link15_yaw"/>
  <link name="link15"/>
  <link name="link16_yaw"/>
  <link name="link16"/>
  <link name="tool"/>
  <joint name="mount_joint" type="fixed">
    <parent link="base_link"/><child link="mount"/>
    <origin xyz="0.2 0.0 0.6" rpy="0 0 0"/>
  </joint>
  <joint name="yaw1" type="revolute">
    <parent link="mount"/><child link="link1_yaw"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="pitch1" type="revolute">
    <parent link="link1_yaw"/><child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="yaw2" type="revolute">
    <parent link="link1"/><child link="link2_yaw"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="pitch2" type="revolute">
    <parent link="link2_yaw"/><child link="link2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="yaw3" type="revolute">
    <parent link="link2"/><child link="link3_yaw"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="pitch3" type="revolute">
    <parent link="link3_yaw"/><child link="link3"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="yaw4" type="revolute">
    <parent link="link3"/><child link="link4_yaw"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="pitch4" type="revolute">
    <parent link="link4_yaw"/><child link="link4"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="yaw5" type="revolute">
    <parent link="link4"/><child link="link5_yaw"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="pitch5" type="revolute">
    <parent link="link5_yaw"/><child link="link5"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="yaw6" type="revolute">
    <parent link="link5"/><child link="link6_yaw"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="pitch6" type="revolute">
    <parent link="link6_yaw"/><child link="link6"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="yaw7" type="revolute">
    <parent link="link6"/><child link="link7_yaw"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="pitch7" type="revolute">
    <parent link="link7_yaw"/><child link="link7"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="yaw8" type="revolute">
    <parent link="link7"/><child link="link8_yaw"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="pitch8" type="revolute">
    <parent link="link8_yaw"/><child link="link8"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="yaw9" type="revolute">
    <parent link="link8"/><child link="link9_yaw"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="pitch9" type="revolute">
    <parent link="link9_yaw"/><child link="link9"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="yaw10" type="revolute">
    <parent link="link9"/><child link="link10_yaw"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="pitch10" type="revolute">
    <parent link="link10_yaw"/><child link="link10"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="yaw11" type="revolute">
    <parent link="link10"/><child link="link11_yaw"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="pitch11" type="revolute">
    <parent link="link11_yaw"/><child link="link11"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="yaw12" type="revolute">
    <parent link="link11"/><child link="link12_yaw"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="pitch12" type="revolute">
    <parent link="link12_yaw"/><child link="link12"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="yaw13" type="revolute">
    <parent link="link12"/><child link="link13_yaw"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="pitch13" type="revolute">
    <parent link="link13_yaw"/><child link="link13"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="yaw14" type="revolute">
    <parent link="link13"/><child link="link14_yaw"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="pitch14" type="revolute">
    <parent link="link14_yaw"/><child link="link14"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="yaw15" type="revolute">
    <parent link="link14"/><child link="link15_yaw"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="pitch15" type="revolute">
    <parent link="link15_yaw"/><child link="link15"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="yaw16" type="revolute">
    <parent link="link15"/><child link="link16_yaw"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="pitch16" type="revolute">
    <parent link="link16_yaw"/><child link="link16"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="10" velocity="1.0"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="link16"/><child link="tool"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
  </joint>
</robot>
