<!--
  A ~1.5 kg X-configuration quadrotor of the 450-size class (the sUAS of the paper).

  Where the numbers come from (ours, from a 450-class build such as a DJI F450 frame with 2212
  motors, 10x4.5 in propellers and a 4S 3000 mAh battery):
    wheelbase 0.45 m motor to motor  ->  arm 0.225 m, rotor at (+-0.159, +-0.159) m
    mass budget 1.50 kg: hub + flight controller + battery 0.90 kg (box 0.16 x 0.16 x 0.08 m),
      four arms 0.05 kg each (carbon tubes), four motor + propeller sets 0.10 kg each.
    MuJoCo computes the inertia from these geoms: I_xx = I_yy ~ 0.015, I_zz ~ 0.027 kg m^2
      (published identifications of 450-class quadrotors give 0.01-0.03 kg m^2).
    rotor thrust 0..8.0 N each (10x4.5 in propeller on a 920 KV motor at 4S gives ~0.8-0.9 kgf):
      thrust-to-weight 4 * 8.0 / (1.5 * 9.81) = 2.17.
    yaw torque / thrust ratio k_m / k_f = 0.016 m (typical of 10 in propellers), sign alternating
      with the spin direction (rotors 0 and 2 spin one way, 1 and 3 the other).
    motor time constant 0.03 s (first-order lag of the ESC + motor + propeller, filterexact).

  Actuators are <general> with gain 1 (force = act, a motor on the rotor site) because the
  <motor> shortcut takes no activation dynamics.

  Meant to be included: <include file="quadrotor.xml"/> merges these sections into the scene.
  Names used by the code: body "drone", freejoint "drone_root", sites "rotor0".."rotor3" and
  "imu", actuators "thrust0".."thrust3", camera "drone_cam".
-->
<mujoco model="quadrotor">
  <default>
    <default class="drone">
      <geom type="box" contype="1" conaffinity="1" rgba="0.25 0.25 0.28 1"/>
      <site type="cylinder" size="0.127 0.004" rgba="0.6 0.7 0.9 0.35"/>
      <general ctrllimited="true" ctrlrange="0 8.0" dyntype="filterexact" dynprm="0.03" gainprm="1"/>
    </default>
  </default>

  <worldbody>
    <body name="drone" pos="0 0 4" childclass="drone">
      <freejoint name="drone_root"/>
      <geom name="drone_hub" size="0.08 0.08 0.04" mass="0.90"/>
      <geom name="drone_arm0" type="capsule" fromto="0 0 0  0.159  0.159 0" size="0.008" mass="0.05"/>
      <geom name="drone_arm1" type="capsule" fromto="0 0 0 -0.159  0.159 0" size="0.008" mass="0.05"/>
      <geom name="drone_arm2" type="capsule" fromto="0 0 0 -0.159 -0.159 0" size="0.008" mass="0.05"/>
      <geom name="drone_arm3" type="capsule" fromto="0 0 0  0.159 -0.159 0" size="0.008" mass="0.05"/>
      <geom name="drone_motor0" type="cylinder" pos=" 0.159  0.159 0.02" size="0.02 0.02" mass="0.10" rgba="0.8 0.2 0.2 1"/>
      <geom name="drone_motor1" type="cylinder" pos="-0.159  0.159 0.02" size="0.02 0.02" mass="0.10"/>
      <geom name="drone_motor2" type="cylinder" pos="-0.159 -0.159 0.02" size="0.02 0.02" mass="0.10"/>
      <geom name="drone_motor3" type="cylinder" pos=" 0.159 -0.159 0.02" size="0.02 0.02" mass="0.10" rgba="0.8 0.2 0.2 1"/>
      <site name="rotor0" pos=" 0.159  0.159 0.045"/>
      <site name="rotor1" pos="-0.159  0.159 0.045"/>
      <site name="rotor2" pos="-0.159 -0.159 0.045"/>
      <site name="rotor3" pos=" 0.159 -0.159 0.045"/>
      <site name="imu" type="box" size="0.01 0.01 0.005" rgba="0 1 0 1"/>
      <camera name="drone_cam" pos="0.1 0 -0.05" xyaxes="0 -1 0 0.5 0 1" fovy="90"/>
    </body>
  </worldbody>

  <actuator>
    <general name="thrust0" class="drone" site="rotor0" gear="0 0 1 0 0  0.016"/>
    <general name="thrust1" class="drone" site="rotor1" gear="0 0 1 0 0 -0.016"/>
    <general name="thrust2" class="drone" site="rotor2" gear="0 0 1 0 0  0.016"/>
    <general name="thrust3" class="drone" site="rotor3" gear="0 0 1 0 0 -0.016"/>
  </actuator>

  <sensor>
    <accelerometer name="drone_accel" site="imu"/>
    <gyro name="drone_gyro" site="imu"/>
    <framequat name="drone_quat" objtype="site" objname="imu"/>
  </sensor>
</mujoco>
