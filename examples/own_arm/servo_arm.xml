<!--
  A two-joint arm written the way MuJoCo Menagerie writes its models, as a user's own arm would
  come: position servos (kp, kv, ctrl and force ranges), no sensors, the implicitfast
  integrator, visual geoms that never collide, a `home` keyframe with servo targets. The numbers
  are made up for the walkthrough of docs/arms.md ("Bring your own arm"); they are not a real
  robot's.

  Upper arm 0.5 m, 2 kg; forearm 0.4 m, 1.2 kg; a 1 kg payload sphere at the forearm's tip, in
  its own body `payload` (its mass is what the controller estimates). Both hinges turn about
  +y in the vertical x-z plane (a positive angle lowers the arm), with armature 0.01 kg m^2 and
  viscous damping 0.1 N m s/rad.
-->
<mujoco model="servo_arm">
  <compiler angle="radian" autolimits="true"/>
  <option integrator="implicitfast"/>

  <default>
    <default class="servo_arm">
      <joint axis="0 1 0" range="-3 3" armature="0.01" damping="0.1"/>
      <position kp="300" kv="20" ctrlrange="-3 3" forcerange="-80 80"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" rgba="0.6 0.65 0.7 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light pos="0 -3 3" dir="0 1 -1"/>
    <body name="upper_arm" childclass="servo_arm">
      <joint name="shoulder"/>
      <inertial pos="0.25 0 0" mass="2" diaginertia="0.002 0.043 0.043"/>
      <geom class="visual" type="capsule" fromto="0 0 0 0.5 0 0" size="0.04"/>
      <body name="forearm" pos="0.5 0 0">
        <joint name="elbow"/>
        <inertial pos="0.2 0 0" mass="1.2" diaginertia="0.001 0.017 0.017"/>
        <geom class="visual" type="capsule" fromto="0 0 0 0.4 0 0" size="0.03"/>
        <body name="payload" pos="0.4 0 0">
          <inertial pos="0 0 0" mass="1" diaginertia="0.001 0.001 0.001"/>
          <geom class="visual" type="sphere" size="0.06" rgba="0.85 0.45 0.2 1"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position class="servo_arm" name="shoulder" joint="shoulder"/>
    <position class="servo_arm" name="elbow" joint="elbow" forcerange="-40 40"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0.3 0.6" ctrl="0.3 0.6"/>
  </keyframe>
</mujoco>
