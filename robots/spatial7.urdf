<?xml version="1.0"?>
<!-- spatial7: a 7-DOF revolute chain with alternating z / y axes and offsets
     (proportions of a light-weight arm). Joint origins are along z; the tool
     frame's x axis points along the last link so the exploring sensor looks
     forward. -->
<robot name="spatial7">
  <link name="base_link"/>
  <link name="link1"/>
  <link name="link2"/>
  <link name="link3"/>
  <link name="link4"/>
  <link name="link5"/>
  <link name="link6"/>
  <link name="link7"/>
  <link name="tool"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.34" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" effort="100" velocity="1.7"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" effort="100" velocity="1.7"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0 0 0.40" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" effort="100" velocity="1.7"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-2.09" upper="2.09" effort="100" velocity="2.2"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0 0 0.40" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" effort="100" velocity="2.3"/>
  </joint>
  <joint name="joint6" type="revolute">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" effort="100" velocity="2.3"/>
  </joint>
  <joint name="joint7" type="revolute">
    <parent link="link6"/><child link="link7"/>
    <origin xyz="0 0 0.126" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.05" upper="3.05" effort="100" velocity="2.3"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="link7"/><child link="tool"/>
    <origin xyz="0 0 0.05" rpy="0 -1.5707963267948966 0"/>
  </joint>
</robot>
