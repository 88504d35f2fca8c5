<!--
  Three-link planar arm: the two-link arm of Calugi, Robertsson and Johansson, "Output Feedback
  Adaptive Control of Robot Manipulators Using Observer Backstepping", IROS 2002, section 6,
  extended by one link with the same conventions (robobs issue 11).

  Point masses m1 = m2 = 1 kg and m3 = 1.5 kg at the link tips, massless links
  l1 = l2 = l3 = 1 m, in the vertical x-z plane. The three hinges turn about -y, so a positive
  angle lifts the arm: q1 is the angle of link 1 from the horizontal (+x), q2 and q3 the angles
  of links 2 and 3 relative to the link before. No damping, friction, armature or joint limits.
  The tip mass of link 3 is its own body, `payload`, so the plant can change its mass at run
  time. See README.md beside this file for the closed-form M(q) and bias of this model.
-->
<mujoco model="planar_3link">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <!-- RK4: the integrator the testbench's accuracy bar is checked with. The timestep is set by
       the scenario (control_period / physics_substeps); this value is only the default. -->
  <!-- No geom collides (all have contype = conaffinity = 0): collision detection is switched
       off, which saves MuJoCo its broad phase at every step and changes nothing else. -->
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>

  <default>
    <default class="arm">
      <joint type="hinge" axis="0 -1 0" damping="0" armature="0" frictionloss="0"/>
      <!-- Visual only: no contacts, no mass (inertia comes from the explicit <inertial> elements). -->
      <geom type="capsule" size="0.025" contype="0" conaffinity="0" group="2" rgba="0.55 0.6 0.7 1"/>
      <motor ctrllimited="false" gear="1"/>
      <!-- A jointless child body with zero inertia is an exact point mass. -->
      <default class="point_mass">
        <geom type="sphere" size="0.06" rgba="0.85 0.45 0.2 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light pos="0 -4 4" dir="0 1 -1"/>
    <body name="link1" childclass="arm">
      <joint name="shoulder_joint"/>
      <!-- A jointed body must carry mass and inertia above mjMINVAL = 1e-15: the link bodies carry
           exactly that, at their joint axis, which changes M(q) by 1e-15 kg m^2 (a few ulp). -->
      <inertial pos="0 0 0" mass="1e-15" diaginertia="1e-15 1e-15 1e-15"/>
      <geom name="link1_geom" fromto="0 0 0 1 0 0"/>
      <body name="tip1" pos="1 0 0" childclass="point_mass">
        <inertial pos="0 0 0" mass="1" diaginertia="0 0 0"/>
        <geom name="tip1_geom"/>
      </body>
      <body name="link2" pos="1 0 0">
        <joint name="elbow_joint"/>
        <inertial pos="0 0 0" mass="1e-15" diaginertia="1e-15 1e-15 1e-15"/>
        <geom name="link2_geom" fromto="0 0 0 1 0 0"/>
        <body name="tip2" pos="1 0 0" childclass="point_mass">
          <inertial pos="0 0 0" mass="1" diaginertia="0 0 0"/>
          <geom name="tip2_geom"/>
        </body>
        <body name="link3" pos="1 0 0">
          <joint name="wrist_joint"/>
          <inertial pos="0 0 0" mass="1e-15" diaginertia="1e-15 1e-15 1e-15"/>
          <geom name="link3_geom" fromto="0 0 0 1 0 0"/>
          <body name="payload" pos="1 0 0" childclass="point_mass">
            <inertial pos="0 0 0" mass="1.5" diaginertia="0 0 0"/>
            <geom name="payload_geom"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="shoulder" joint="shoulder_joint" class="arm"/>
    <motor name="elbow" joint="elbow_joint" class="arm"/>
    <motor name="wrist" joint="wrist_joint" class="arm"/>
  </actuator>

  <sensor>
    <jointpos name="shoulder_pos" joint="shoulder_joint"/>
    <jointpos name="elbow_pos" joint="elbow_joint"/>
    <jointpos name="wrist_pos" joint="wrist_joint"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0 0 0"/>
  </keyframe>
</mujoco>
