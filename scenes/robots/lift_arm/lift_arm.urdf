<?xml version="1.0"?>
<!-- lift_arm: a synthetic 7-joint arm (a prismatic lift under a 6-joint arm) written for prophet's
     tests of robots it was not built around. Collision geometry is URDF primitives only (box,
     cylinder, sphere); it has a prismatic joint, a joint about a negative axis, joints about x and
     y, and a fixed joint with a rotation in the middle of the chain. Dimensions are made up (about
     the size of a UR5). Written for this project; no third-party source. -->
<robot name="lift_arm">
  <link name="base_link">
    <visual><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.12" length="0.1"/></geometry></visual>
    <collision><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.12" length="0.1"/></geometry></collision>
  </link>
  <joint name="lift" type="prismatic">
    <parent link="base_link"/><child link="carriage"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.3" velocity="0.4" effort="500"/>
  </joint>
  <link name="carriage">
    <collision><origin xyz="0 0 0.06"/><geometry><box size="0.16 0.16 0.12"/></geometry></collision>
  </link>
  <joint name="turn" type="revolute">
    <parent link="carriage"/><child link="shoulder"/>
    <origin xyz="0 0 0.12"/><axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" velocity="2.0" effort="150"/>
  </joint>
  <link name="shoulder">
    <collision><origin xyz="0 0 0.07"/><geometry><cylinder radius="0.06" length="0.14"/></geometry></collision>
  </link>
  <joint name="shoulder_pitch" type="revolute">
    <parent link="shoulder"/><child link="upper_arm"/>
    <origin xyz="0 0 0.14"/><axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" velocity="2.0" effort="150"/>
  </joint>
  <link name="upper_arm">
    <collision><origin xyz="0 0 0.21"/><geometry><box size="0.08 0.08 0.42"/></geometry></collision>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/><child link="forearm"/>
    <origin xyz="0 0 0.42"/><axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" velocity="2.5" effort="100"/>
  </joint>
  <link name="forearm">
    <collision><origin xyz="0 0 0.18"/><geometry><cylinder radius="0.045" length="0.36"/></geometry></collision>
  </link>
  <joint name="wrist_mount_joint" type="fixed">
    <parent link="forearm"/><child link="wrist_mount"/>
    <origin xyz="0 0 0.36" rpy="0 0 1.5707963267948966"/>
  </joint>
  <link name="wrist_mount">
    <collision><geometry><sphere radius="0.05"/></geometry></collision>
  </link>
  <joint name="wrist_roll" type="revolute">
    <parent link="wrist_mount"/><child link="wrist"/>
    <origin xyz="0 0 0.02"/><axis xyz="0 0 -1"/>
    <limit lower="-3.0" upper="3.0" velocity="3.0" effort="30"/>
  </joint>
  <link name="wrist">
    <collision><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.04" length="0.1"/></geometry></collision>
  </link>
  <joint name="wrist_pitch" type="revolute">
    <parent link="wrist"/><child link="hand"/>
    <origin xyz="0 0 0.1"/><axis xyz="1 0 0"/>
    <limit lower="-2.2" upper="2.2" velocity="3.0" effort="30"/>
  </joint>
  <link name="hand">
    <collision><geometry><sphere radius="0.045"/></geometry></collision>
  </link>
  <joint name="flange_roll" type="revolute">
    <parent link="hand"/><child link="flange"/>
    <origin xyz="0 0 0.05"/><axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" velocity="3.0" effort="30"/>
  </joint>
  <link name="flange">
    <collision><origin xyz="0 0 0.02"/><geometry><box size="0.07 0.05 0.04"/></geometry></collision>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="flange"/><child link="tool0"/>
    <origin xyz="0 0 0.09"/>
  </joint>
  <link name="tool0"/>
</robot>
