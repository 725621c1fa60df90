<?xml version="1.0"?>
<!-- A small three-fingered test hand, written by hand: it shows that the grasp synthesis
     (ar601m_grasp.grasp) reads any hand with mimic joints and named fingertip frames from its
     URDF, not only the AR-601M's. A one-joint "arm" (a wrist) carries the palm.

     Frames: the palm link "hand" has x along the fingers, y across them (thumb and index at
     +y), z out of the palm (the palm normal). Its palm frame "palm" sits on the palm's
     surface with its axes deliberately permuted: palm x = the palm normal, palm y = along
     the fingers, palm z = across them. That is NOT the AR-601M's convention (x along the
     fingers, z the palm normal): the solver must derive the axes, not assume them.
     Fingers: a proximal joint and one mimic joint each, phalanges are cylinders along the
     link's +x (radius 8 mm), flexing about -y (index, middle: the tips curl towards +z) or,
     for the thumb, which starts 60 degrees out of the palm plane and opposes the index,
     about its own +y (its tip swings down towards the index). Tip frames sit on the pads.
     Thumb-index tip distance: 0.135 m open, 0.023 m at the closest. -->
<robot name="three_finger_hand">
  <material name="grey"><color rgba="0.6 0.6 0.6 1"/></material>

  <link name="base_link">
    <inertial><mass value="1.0"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <!-- One "arm" joint, so that the palm moves relative to the base as on a real arm. -->
  <joint name="wrist" type="revolute">
    <parent link="base_link"/>
    <child link="hand"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.5" upper="1.5" effort="5.0" velocity="2.0"/>
  </joint>
  <link name="hand">
    <inertial><origin xyz="0.04 0 -0.01"/><mass value="0.2"/><inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0002"/></inertial>
    <visual><origin xyz="0.04 0 -0.01"/><geometry><box size="0.08 0.07 0.02"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0.04 0 -0.01"/><geometry><box size="0.08 0.07 0.02"/></geometry></collision>
  </link>
  <joint name="palm_joint" type="fixed">
    <parent link="hand"/>
    <child link="palm"/>
    <origin xyz="0.04 0 0" rpy="-1.5707963 -1.5707963 0"/>
  </joint>
  <link name="palm"/>

  <!-- Index: proximal 0.045 m + distal 0.035 m at y = +0.02, just inside the palm. -->
  <joint name="index_proximal" type="revolute">
    <parent link="hand"/>
    <child link="index_proximal_link"/>
    <origin xyz="0.08 0.02 -0.005" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="1.6" effort="1.0" velocity="2.0"/>
  </joint>
  <link name="index_proximal_link">
    <inertial><origin xyz="0.0225 0 0"/><mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
    <collision><origin xyz="0.0225 0 0" rpy="0 1.5707963 0"/><geometry><cylinder radius="0.008" length="0.045"/></geometry></collision>
  </link>
  <joint name="index_distal" type="revolute">
    <parent link="index_proximal_link"/>
    <child link="index_distal_link"/>
    <origin xyz="0.045 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="1.6" effort="1.0" velocity="2.0"/>
    <mimic joint="index_proximal" multiplier="1.0" offset="0"/>
  </joint>
  <link name="index_distal_link">
    <inertial><origin xyz="0.0175 0 0"/><mass value="0.008"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
    <collision><origin xyz="0.0175 0 0" rpy="0 1.5707963 0"/><geometry><cylinder radius="0.008" length="0.035"/></geometry></collision>
  </link>
  <joint name="index_tip_joint" type="fixed">
    <parent link="index_distal_link"/>
    <child link="index_tip"/>
    <origin xyz="0.032 0 0.008" rpy="0 0 0"/>
  </joint>
  <link name="index_tip"/>

  <!-- Middle: the index's twin at y = -0.01. -->
  <joint name="middle_proximal" type="revolute">
    <parent link="hand"/>
    <child link="middle_proximal_link"/>
    <origin xyz="0.08 -0.01 -0.005" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="1.6" effort="1.0" velocity="2.0"/>
  </joint>
  <link name="middle_proximal_link">
    <inertial><origin xyz="0.0225 0 0"/><mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
    <collision><origin xyz="0.0225 0 0" rpy="0 1.5707963 0"/><geometry><cylinder radius="0.008" length="0.045"/></geometry></collision>
  </link>
  <joint name="middle_distal" type="revolute">
    <parent link="middle_proximal_link"/>
    <child link="middle_distal_link"/>
    <origin xyz="0.045 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="1.6" effort="1.0" velocity="2.0"/>
    <mimic joint="middle_proximal" multiplier="1.0" offset="0"/>
  </joint>
  <link name="middle_distal_link">
    <inertial><origin xyz="0.0175 0 0"/><mass value="0.008"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
    <collision><origin xyz="0.0175 0 0" rpy="0 1.5707963 0"/><geometry><cylinder radius="0.008" length="0.035"/></geometry></collision>
  </link>
  <joint name="middle_tip_joint" type="fixed">
    <parent link="middle_distal_link"/>
    <child link="middle_tip"/>
    <origin xyz="0.032 0 0.008" rpy="0 0 0"/>
  </joint>
  <link name="middle_tip"/>

  <!-- Thumb: base 0.04 m in front of the palm near the wrist, on the index's side, pointing
       60 deg out of the palm plane; distal mimic 0.8. Its pad faces its local -z. -->
  <joint name="thumb_proximal" type="revolute">
    <parent link="hand"/>
    <child link="thumb_proximal_link"/>
    <origin xyz="0.02 0.02 0.04" rpy="0 -1.0471976 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="1.5" effort="1.0" velocity="2.0"/>
  </joint>
  <link name="thumb_proximal_link">
    <inertial><origin xyz="0.0225 0 0"/><mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
    <collision><origin xyz="0.0225 0 0" rpy="0 1.5707963 0"/><geometry><cylinder radius="0.008" length="0.045"/></geometry></collision>
  </link>
  <joint name="thumb_distal" type="revolute">
    <parent link="thumb_proximal_link"/>
    <child link="thumb_distal_link"/>
    <origin xyz="0.045 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="1.2" effort="1.0" velocity="2.0"/>
    <mimic joint="thumb_proximal" multiplier="0.8" offset="0"/>
  </joint>
  <link name="thumb_distal_link">
    <inertial><origin xyz="0.0175 0 0"/><mass value="0.008"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
    <collision><origin xyz="0.0175 0 0" rpy="0 1.5707963 0"/><geometry><cylinder radius="0.008" length="0.035"/></geometry></collision>
  </link>
  <joint name="thumb_tip_joint" type="fixed">
    <parent link="thumb_distal_link"/>
    <child link="thumb_tip"/>
    <origin xyz="0.032 0 -0.008" rpy="0 0 0"/>
  </joint>
  <link name="thumb_tip"/>
</robot>
