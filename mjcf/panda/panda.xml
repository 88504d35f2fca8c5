<!--
  Franka Emika Panda, arm only (seven hinges, no gripper), with torque motors and a payload body
  at the flange, for the robobs testbench (issue 11).

  Source of every dynamic number (body frames, link masses, centres of mass, full inertia
  tensors, armature, joint axes and ranges, the `home` keyframe, the flange offset): MuJoCo
  Menagerie, franka_emika_panda/panda_nohand.xml, https://github.com/google-deepmind/mujoco_menagerie
  (commit b4d7d138e6cfa95fe39eedbf8332168e24a53ec5; the same numbers at 9f1b308338c5),
  Apache-2.0. Menagerie took the inertial parameters from franka_ros,
  franka_description/robots/inertial.yaml, https://github.com/frankaemika/franka_ros.

  Changed from Menagerie (README.md beside this file says why):
  - meshes replaced by primitive visual geoms (capsules, cylinders, a sphere); no collision geoms;
  - Menagerie's position servos (`general`, kp 4500/3500/2000) replaced by torque `motor`s, gear 1,
    no ctrl limits; the Panda's torque limits (87 Nm joints 1-4, 12 Nm joints 5-7) belong to the
    scenario's torque_limit; one `jointpos` sensor per joint;
  - joint damping 0 here (Menagerie: 1 N m s/rad): damping is a plant option of the scenario
    that the controller does not know;
  - integrator RK4 (Menagerie: implicit), collision detection disabled;
  - body `payload`, a 2 kg point mass at the flange (Menagerie's attachment_site, 0.107 m past
    joint 7 along its axis).
-->
<mujoco model="panda">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <!-- RK4: the testbench's integrator; the timestep is set by the scenario
       (control_period / physics_substeps), this value is only the default. -->
  <!-- No geom collides (all have contype = conaffinity = 0): collision detection is off. -->
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>

  <default>
    <default class="panda">
      <joint type="hinge" axis="0 0 1" range="-2.8973 2.8973" armature="0.1" damping="0"
          frictionloss="0"/>
      <motor ctrllimited="false" gear="1"/>
      <site size="0.001" rgba="0.5 0.5 0.5 0.3" group="4"/>
      <!-- Visual only: no contacts, no mass (inertia comes from the explicit <inertial> elements). -->
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" rgba="0.901961 0.921569 0.929412 1"/>
        <!-- A joint housing: a cylinder along the joint axis at the body origin. -->
        <default class="housing">
          <geom type="cylinder" size="0.06 0.06" rgba="0.25 0.25 0.25 1"/>
        </default>
        <default class="wrist_housing">
          <geom type="cylinder" size="0.045 0.05" rgba="0.25 0.25 0.25 1"/>
        </default>
        <default class="segment">
          <geom type="capsule" size="0.05"/>
        </default>
        <default class="point_mass">
          <geom type="sphere" size="0.035" rgba="0.85 0.45 0.2 1"/>
        </default>
      </default>
    </default>
  </default>

  <worldbody>
    <light name="top" pos="0 0 2" mode="trackcom"/>
    <body name="link0" childclass="panda">
      <inertial mass="0.629769" pos="-0.041018 -0.00014 0.049974"
          fullinertia="0.00315 0.00388 0.004285 8.2904e-7 0.00015 8.2299e-6"/>
      <geom name="link0_geom" class="visual" type="cylinder" fromto="0 0 0 0 0 0.14" size="0.09"/>
      <body name="link1" pos="0 0 0.333">
        <inertial mass="4.970684" pos="0.003875 0.002081 -0.04762"
            fullinertia="0.70337 0.70661 0.0091170 -0.00013900 0.0067720 0.019169"/>
        <joint name="joint1"/>
        <geom name="link1_geom" class="segment" fromto="0 0 -0.19 0 0 -0.06"/>
        <body name="link2" quat="1 -1 0 0">
          <inertial mass="0.646926" pos="-0.003141 -0.02872 0.003495"
              fullinertia="0.0079620 2.8110e-2 2.5995e-2 -3.925e-3 1.0254e-2 7.04e-4"/>
          <joint name="joint2" range="-1.7628 1.7628"/>
          <geom name="link2_housing" class="housing"/>
          <geom name="link2_geom" class="segment" fromto="0 -0.06 0 0 -0.25 0"/>
          <body name="link3" pos="0 -0.316 0" quat="1 1 0 0">
            <inertial mass="3.228604" pos="2.7518e-2 3.9252e-2 -6.6502e-2"
                fullinertia="3.7242e-2 3.6155e-2 1.083e-2 -4.761e-3 -1.1396e-2 -1.2805e-2"/>
            <joint name="joint3"/>
            <geom name="link3_geom" class="segment" fromto="0 0 -0.07 0.0825 0 -0.07"/>
            <body name="link4" pos="0.0825 0 0" quat="1 1 0 0">
              <inertial mass="3.587895" pos="-5.317e-2 1.04419e-1 2.7454e-2"
                  fullinertia="2.5853e-2 1.9552e-2 2.8323e-2 7.796e-3 -1.332e-3 8.641e-3"/>
              <joint name="joint4" range="-3.0718 -0.0698"/>
              <geom name="link4_housing" class="housing"/>
              <geom name="link4_geom" class="segment" fromto="0 0 0 -0.0825 0.07 0"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="1 -1 0 0">
                <inertial mass="1.225946" pos="-1.1953e-2 4.1065e-2 -3.8437e-2"
                    fullinertia="3.5549e-2 2.9474e-2 8.627e-3 -2.117e-3 -4.037e-3 2.29e-4"/>
                <joint name="joint5"/>
                <geom name="link5_geom" class="segment" fromto="0 0 -0.31 0 0 -0.06"/>
                <body name="link6" quat="1 1 0 0">
                  <inertial mass="1.666555" pos="6.0149e-2 -1.4117e-2 -1.0517e-2"
                      fullinertia="1.964e-3 4.354e-3 5.433e-3 1.09e-4 -1.158e-3 3.41e-4"/>
                  <joint name="joint6" range="-0.0175 3.7525"/>
                  <geom name="link6_housing" class="wrist_housing"/>
                  <geom name="link6_geom" class="segment" size="0.04" fromto="0 0 0 0.088 0 0"/>
                  <body name="link7" pos="0.088 0 0" quat="1 1 0 0">
                    <inertial mass="7.35522e-01" pos="1.0517e-2 -4.252e-3 6.1597e-2"
                        fullinertia="1.2516e-2 1.0027e-2 4.815e-3 -4.28e-4 -1.196e-3 -7.41e-4"/>
                    <joint name="joint7"/>
                    <geom name="link7_housing" class="wrist_housing"/>
                    <geom name="link7_geom" class="visual" type="cylinder" fromto="0 0 0.05 0 0 0.107"
                        size="0.04"/>
                    <site name="attachment_site" pos="0 0 0.107" quat="0.3826834 0 0 0.9238795"/>
                    <!-- The unknown payload: a jointless point mass at the flange. -->
                    <body name="payload" pos="0 0 0.107" quat="0.3826834 0 0 0.9238795">
                      <inertial pos="0 0 0" mass="2" diaginertia="0 0 0"/>
                      <geom name="payload_geom" class="point_mass"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="joint1" joint="joint1" class="panda"/>
    <motor name="joint2" joint="joint2" class="panda"/>
    <motor name="joint3" joint="joint3" class="panda"/>
    <motor name="joint4" joint="joint4" class="panda"/>
    <motor name="joint5" joint="joint5" class="panda"/>
    <motor name="joint6" joint="joint6" class="panda"/>
    <motor name="joint7" joint="joint7" class="panda"/>
  </actuator>

  <sensor>
    <jointpos name="joint1_pos" joint="joint1"/>
    <jointpos name="joint2_pos" joint="joint2"/>
    <jointpos name="joint3_pos" joint="joint3"/>
    <jointpos name="joint4_pos" joint="joint4"/>
    <jointpos name="joint5_pos" joint="joint5"/>
    <jointpos name="joint6_pos" joint="joint6"/>
    <jointpos name="joint7_pos" joint="joint7"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0 0 0 -1.57079 0 1.57079 -0.7853"/>
  </keyframe>
</mujoco>
