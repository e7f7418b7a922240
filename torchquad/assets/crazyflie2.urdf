<?xml version="1.0"?>
<!-- Crazyflie 2.x for torchquad, written from the figures cited in torchquad/airframe.py:
     mass and inertia: MuJoCo Menagerie bitcraze_crazyflie_2 (Landry 2015 system identification);
     rotor layout (X, arm 0.0397 m) and km/kf: gym-pybullet-drones cf2x.urdf.
     The props are massless frames: the base inertial already holds the whole vehicle.
     Rotors are numbered as Bitcraze's M1..M4 (front-right, back-right, back-left, front-left);
     rotor_spin is the sign of each rotor's reaction torque about body +z (M1/M3 turn counter-clockwise
     seen from above: -1; M2/M4 clockwise: +1), as in the Bitcraze firmware's power distribution. -->
<robot name="crazyflie2">
  <torchquad thrust_to_weight="1.9" moment_scale="0.01" torque_to_thrust="0.025126582278481014" rotor_spin="-1 1 -1 1"/>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.027"/>
      <inertia ixx="2.3951e-5" ixy="0" ixz="0" iyy="2.3951e-5" iyz="0" izz="3.2347e-5"/>
    </inertial>
  </link>
  <link name="prop1_link"/>
  <link name="prop2_link"/>
  <link name="prop3_link"/>
  <link name="prop4_link"/>
  <joint name="prop1_joint" type="fixed">
    <parent link="base_link"/><child link="prop1_link"/>
    <origin xyz="0.028072139213105935 -0.028072139213105935 0" rpy="0 0 0"/>
  </joint>
  <joint name="prop2_joint" type="fixed">
    <parent link="base_link"/><child link="prop2_link"/>
    <origin xyz="-0.028072139213105935 -0.028072139213105935 0" rpy="0 0 0"/>
  </joint>
  <joint name="prop3_joint" type="fixed">
    <parent link="base_link"/><child link="prop3_link"/>
    <origin xyz="-0.028072139213105935 0.028072139213105935 0" rpy="0 0 0"/>
  </joint>
  <joint name="prop4_joint" type="fixed">
    <parent link="base_link"/><child link="prop4_link"/>
    <origin xyz="0.028072139213105935 0.028072139213105935 0" rpy="0 0 0"/>
  </joint>
</robot>
