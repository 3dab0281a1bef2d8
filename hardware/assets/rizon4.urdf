<?xml version="1.0"?>
<!--
  Flexiv Rizon 4 (current joint7 origin) with a 2F-85-class parallel gripper.
  Joint origins, axes, hard limits, velocity and effort limits, link masses and centres of mass
  follow the published kinematics description; the soft limits the controller is commanded within
  live in hardware/kinematics.py. Geometry is simple cylinders and boxes, and inertias are those
  of these shapes with the published masses.

  Frames: flange is 0.081 m along the joint7 axis. The gripper is mounted turned 180 deg about the
  flange z axis, so that at the home posture its jaw axis (gripper and tcp x) points along base +x
  and a top-down grasp at yaw 0 is the home orientation. tcp is 0.20 m along the flange z axis, at
  the lower ends of the finger pads, midway between them, with the gripper's axes: the jaws close
  along tcp x. Each finger joint value is that jaw's inner face distance from the centre line
  (x = +q for left, x = -q for right): 0.0425 is fully open (85 mm between the pads), 0 is closed.
-->
<robot name="rizon4_2f85">
  <material name="arm_white"><color rgba="0.92 0.92 0.92 1"/></material>
  <material name="joint_grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="gripper_black"><color rgba="0.12 0.12 0.12 1"/></material>
  <material name="pad_orange"><color rgba="0.9 0.45 0.1 1"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.09" rpy="0 0 0"/>
      <mass value="3.8"/>
      <inertia ixx="0.0113129" ixy="0" ixz="0" iyy="0.0113129" iyz="0" izz="0.00931"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0725" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.145"/></geometry>
      <material name="arm_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0725" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.145"/></geometry>
    </collision>
  </link>

  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <mass value="3.6"/>
      <inertia ixx="0.0135525" ixy="0" ixz="0" iyy="0.0135525" iyz="0" izz="0.005445"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.19"/></geometry>
      <material name="arm_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.19"/></geometry>
    </collision>
  </link>

  <link name="link2">
    <inertial>
      <origin xyz="0 0.04 0.1" rpy="0 0 0"/>
      <mass value="2.7"/>
      <inertia ixx="0.00938813" ixy="0" ixz="0" iyy="0.00938813" iyz="0" izz="0.003375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.185"/></geometry>
      <material name="arm_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.185"/></geometry>
    </collision>
  </link>

  <link name="link3">
    <inertial>
      <origin xyz="-0.01 0 0.14" rpy="0 0 0"/>
      <mass value="2.4"/>
      <inertia ixx="0.006995" ixy="0" ixz="0" iyy="0.006995" iyz="0" izz="0.00243"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.095" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.17"/></geometry>
      <material name="arm_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.095" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.17"/></geometry>
    </collision>
  </link>

  <link name="link4">
    <inertial>
      <origin xyz="-0.01 0.03 0.1" rpy="0 0 0"/>
      <mass value="2.4"/>
      <inertia ixx="0.00734" ixy="0" ixz="0" iyy="0.00734" iyz="0" izz="0.00243"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0975" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.175"/></geometry>
      <material name="arm_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0975" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.175"/></geometry>
    </collision>
  </link>

  <link name="link5">
    <inertial>
      <origin xyz="0 0 0.14" rpy="0 0 0"/>
      <mass value="2.3"/>
      <inertia ixx="0.00645917" ixy="0" ixz="0" iyy="0.00645917" iyz="0" izz="0.00184"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.095" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.17"/></geometry>
      <material name="arm_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.095" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.17"/></geometry>
    </collision>
  </link>

  <link name="link6">
    <inertial>
      <origin xyz="0.02 0.06 0.07" rpy="0 0 0"/>
      <mass value="2.2"/>
      <inertia ixx="0.002365" ixy="0" ixz="0" iyy="0.002365" iyz="0" izz="0.00176"/>
    </inertial>
    <visual>
      <origin xyz="0 0.02 0.055" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.09"/></geometry>
      <material name="arm_white"/>
    </visual>
    <collision>
      <origin xyz="0 0.02 0.055" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.09"/></geometry>
    </collision>
  </link>

  <link name="link7">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.000571667" ixy="0" ixz="0" iyy="0.000571667" iyz="0" izz="0.00049"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.07"/></geometry>
      <material name="arm_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.07"/></geometry>
    </collision>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.155" rpy="0 0 -3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8798" upper="2.8798" velocity="2.0944" effort="123"/>
  </joint>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0.03 0.21" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.3562" upper="2.3562" velocity="2.0944" effort="123"/>
  </joint>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0.035 0.205" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543" upper="3.0543" velocity="2.4435" effort="64"/>
  </joint>

  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="-0.02 -0.03 0.19" rpy="0 0 -3.141592653589793"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.9548" upper="2.7751" velocity="2.4435" effort="64"/>
  </joint>

  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="-0.02 0.025 0.195" rpy="0 0 -3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543" upper="3.0543" velocity="4.8869" effort="39"/>
  </joint>

  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0.03 0.19" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.4835" upper="4.6251" velocity="4.8869" effort="39"/>
  </joint>

  <joint name="joint7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="-0.015 0.073 0.11" rpy="0 -1.5707963267948966 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543" upper="3.0543" velocity="4.8869" effort="39"/>
  </joint>

  <link name="flange">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-07" ixy="0" ixz="0" iyy="1e-07" iyz="0" izz="1e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.003" rpy="0 0 0"/>
      <geometry><cylinder radius="0.032" length="0.006"/></geometry>
      <material name="joint_grey"/>
    </visual>
  </link>

  <joint name="flange_joint" type="fixed">
    <parent link="link7"/>
    <child link="flange"/>
    <origin xyz="0 0 0.081" rpy="0 0 -3.141592653589793"/>
  </joint>

  <link name="gripper_base">
    <inertial>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <mass value="0.925"/>
      <inertia ixx="0.00281354" ixy="0" ixz="0" iyy="0.00200417" iyz="0" izz="0.00179604"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><box size="0.08 0.13 0.14"/></geometry>
      <material name="gripper_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><box size="0.08 0.13 0.14"/></geometry>
    </collision>
  </link>

  <joint name="flange_to_gripper" type="fixed">
    <parent link="flange"/>
    <child link="gripper_base"/>
    <origin xyz="0 0 0" rpy="0 0 3.141592653589793"/>
  </joint>

  <link name="left_finger">
    <inertial>
      <origin xyz="0.005 0 0.035" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.70167e-05" ixy="0" ixz="0" iyy="1.54167e-05" iyz="0" izz="2.43333e-06"/>
    </inertial>
    <visual>
      <origin xyz="0.005 0 0.0075" rpy="0 0 0"/>
      <geometry><box size="0.01 0.022 0.015"/></geometry>
      <material name="gripper_black"/>
    </visual>
    <collision>
      <origin xyz="0.005 0 0.0075" rpy="0 0 0"/>
      <geometry><box size="0.01 0.022 0.015"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.005 0 0.0375" rpy="0 0 0"/>
      <geometry><box size="0.01 0.022 0.045"/></geometry>
      <material name="pad_orange"/>
    </visual>
    <collision>
      <origin xyz="0.005 0 0.0375" rpy="0 0 0"/>
      <geometry><box size="0.01 0.022 0.045"/></geometry>
    </collision>
  </link>

  <joint name="left_finger_joint" type="prismatic">
    <parent link="gripper_base"/>
    <child link="left_finger"/>
    <origin xyz="0 0 0.14" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.0425" velocity="0.15" effort="120"/>
  </joint>

  <link name="right_finger">
    <inertial>
      <origin xyz="-0.005 0 0.035" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.70167e-05" ixy="0" ixz="0" iyy="1.54167e-05" iyz="0" izz="2.43333e-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.005 0 0.0075" rpy="0 0 0"/>
      <geometry><box size="0.01 0.022 0.015"/></geometry>
      <material name="gripper_black"/>
    </visual>
    <collision>
      <origin xyz="-0.005 0 0.0075" rpy="0 0 0"/>
      <geometry><box size="0.01 0.022 0.015"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.005 0 0.0375" rpy="0 0 0"/>
      <geometry><box size="0.01 0.022 0.045"/></geometry>
      <material name="pad_orange"/>
    </visual>
    <collision>
      <origin xyz="-0.005 0 0.0375" rpy="0 0 0"/>
      <geometry><box size="0.01 0.022 0.045"/></geometry>
    </collision>
  </link>

  <joint name="right_finger_joint" type="prismatic">
    <parent link="gripper_base"/>
    <child link="right_finger"/>
    <origin xyz="0 0 0.14" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="0" upper="0.0425" velocity="0.15" effort="120"/>
  </joint>

  <link name="tcp">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-07" ixy="0" ixz="0" iyy="1e-07" iyz="0" izz="1e-07"/>
    </inertial>
  </link>

  <joint name="gripper_to_tcp" type="fixed">
    <parent link="gripper_base"/>
    <child link="tcp"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
  </joint>
</robot>
