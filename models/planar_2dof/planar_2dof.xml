<!--
  Planar 2R arm of section 3.1 of "Modeling, Simulation and Control of 3-DOF Redundant Fault
  Tolerant Robots by Means of Adaptive Inertia": two revolute joints about vertical axes, a
  tool payload at the tip. The paper gives no numbers; every value is chosen for a small
  industrial arm and justified in README.md. Units: SI (m, kg, s, rad, N·m, V, A, Ω, H).

  Joint armature, damping and frictionloss are the rotor inertia, viscous and Coulomb friction
  of each motor reflected through its gear (N², N², N); the motor-side values are kept in
  <custom> and tests/test_models.py checks the two agree.
-->
<mujoco model="planar_2dof">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="implicitfast"/>

  <custom>
    <numeric name="drive_rotor_inertia" data="1.4e-5 0.6e-5"/>  <!-- J_m [kg·m²] -->
    <numeric name="drive_rotor_damping" data="1.2e-5 0.6e-5"/>  <!-- b_m [N·m·s/rad] -->
    <numeric name="drive_rotor_coulomb" data="0.006 0.004"/>    <!-- τc_m [N·m] -->
    <numeric name="encoder_counts_per_rev" data="16384 16384"/>
  </custom>

  <default>
    <default class="planar">
      <joint type="hinge" axis="0 0 1" limited="true"/>
      <geom contype="0" conaffinity="0" density="0" group="2"/>
      <site group="4"/>
      <equality solref="0.002 1" solimp="0.99 0.9999 0.001 0.5 2"/>
      <default class="link">
        <geom type="capsule" size="0.03" rgba="0.2 0.55 0.35 1"/>
      </default>
      <default class="housing">
        <geom type="cylinder" size="0.045 0.04" rgba="0.25 0.25 0.28 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="planar">
      <geom name="pedestal" type="cylinder" size="0.08 0.15" pos="0 0 0.15" rgba="0.3 0.3 0.32 1"/>
      <body name="link1" pos="0 0 0.35">
        <joint name="joint1" range="-2.9 2.9" armature="0.0896" damping="0.0768" frictionloss="0.48"/>
        <inertial pos="0.14 0 0" mass="4.0" diaginertia="0.006 0.035 0.035"/>
        <geom class="housing" name="housing1"/>
        <geom class="link" name="link1" fromto="0 0 0 0.30 0 0"/>
        <body name="link2" pos="0.30 0 -0.05">
          <joint name="joint2" range="-2.6 2.6" armature="0.015" damping="0.015" frictionloss="0.2"/>
          <inertial pos="0.10 0 0" mass="2.2" diaginertia="0.002 0.013 0.013"/>
          <geom class="housing" name="housing2" size="0.04 0.035"/>
          <geom class="link" name="link2" fromto="0 0 0 0.25 0 0" size="0.025"/>
          <body name="payload" pos="0.25 0 -0.05">
            <!-- tool and payload: 0.5 kg, a sphere of radius 3.5 cm, I = 2/5 m r² -->
            <inertial pos="0 0 0" mass="0.5" diaginertia="2.45e-4 2.45e-4 2.45e-4"/>
            <geom name="tool" type="cylinder" size="0.01 0.04" pos="0 0 0.02" rgba="0.6 0.6 0.65 1"/>
            <geom name="payload" type="sphere" size="0.035" pos="0 0 -0.025" rgba="0.2 0.5 0.8 1"/>
            <site name="end_effector" pos="0 0 0" size="0.01"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <equality>
    <joint name="lock_joint1" class="planar" joint1="joint1" active="false"/>
    <joint name="lock_joint2" class="planar" joint1="joint2" active="false"/>
  </equality>

  <actuator>
    <dcmotor name="joint1" joint="joint1" gear="80" input="ff" resistance="1.1"
      motorconst="0.055 0.055" inductance="0.0011 0" saturation="0.30 0 0" controller="0 0 0 0 0 48"/>
    <dcmotor name="joint2" joint="joint2" gear="50" input="ff" resistance="2.0"
      motorconst="0.040 0.040" inductance="0.0016 0" saturation="0.16 0 0" controller="0 0 0 0 0 48"/>
  </actuator>

  <sensor>
    <jointpos name="joint1_pos" joint="joint1"/>
    <jointpos name="joint2_pos" joint="joint2"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0.3 1.2"/>
  </keyframe>
</mujoco>
