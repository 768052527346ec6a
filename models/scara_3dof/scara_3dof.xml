<!--
  Redundant SCARA, first three axes (revolute, vertical): the arm of Fig. 1 of
  "Modeling, Simulation and Control of 3-DOF Redundant Fault Tolerant Robots by Means of
  Adaptive Inertia". The paper gives no numbers; every value below is chosen for a small
  industrial SCARA and justified in README.md (parameter table). Units: SI (m, kg, s, rad,
  N·m, V, A, Ω, H).

  Single source of truth: Python reads every physical parameter from the compiled model.
  Joint armature, damping and frictionloss are the rotor inertia, viscous and Coulomb
  friction of each motor reflected through its gear (N², N², N); the motor-side values are
  kept in <custom> and tests/test_models.py checks the two agree.
-->
<mujoco model="scara_3dof">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="implicitfast"/>

  <custom>
    <!-- motor-side drive data, one value per joint (joint1 joint2 joint3) -->
    <numeric name="drive_rotor_inertia" data="2.6e-5 1.4e-5 0.6e-5"/>  <!-- J_m [kg·m²] -->
    <numeric name="drive_rotor_damping" data="2.0e-5 1.2e-5 0.6e-5"/>  <!-- b_m [N·m·s/rad] -->
    <numeric name="drive_rotor_coulomb" data="0.010 0.006 0.004"/>     <!-- τc_m [N·m] -->
    <!-- incremental encoder on the motor shaft, quadrature-decoded counts per motor revolution -->
    <numeric name="encoder_counts_per_rev" data="16384 16384 16384"/>
  </custom>

  <default>
    <default class="scara">
      <joint type="hinge" axis="0 0 1" limited="true"/>
      <geom contype="0" conaffinity="0" density="0" group="2"/>
      <site group="4"/>
      <equality solref="0.002 1" solimp="0.99 0.9999 0.001 0.5 2"/>
      <default class="link">
        <geom type="capsule" size="0.035" rgba="0.85 0.45 0.1 1"/>
      </default>
      <default class="housing">
        <geom type="cylinder" size="0.055 0.045" rgba="0.25 0.25 0.28 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="scara">
      <geom name="pedestal" type="cylinder" size="0.09 0.2" pos="0 0 0.2" rgba="0.3 0.3 0.32 1"/>
      <body name="link1" pos="0 0 0.45">
        <joint name="joint1" range="-2.9 2.9" armature="0.1664" damping="0.128" frictionloss="0.8"/>
        <inertial pos="0.160 0 0" mass="6.5" diaginertia="0.012 0.075 0.075"/>
        <geom class="housing" name="housing1"/>
        <geom class="link" name="link1" fromto="0 0 0 0.325 0 0"/>
        <body name="link2" pos="0.325 0 -0.06">
          <joint name="joint2" range="-2.6 2.6" armature="0.0896" damping="0.0768" frictionloss="0.48"/>
          <inertial pos="0.125 0 0" mass="4.0" diaginertia="0.006 0.035 0.035"/>
          <geom class="housing" name="housing2"/>
          <geom class="link" name="link2" fromto="0 0 0 0.275 0 0"/>
          <body name="link3" pos="0.275 0 -0.06">
            <joint name="joint3" range="-2.6 2.6" armature="0.015" damping="0.015" frictionloss="0.2"/>
            <inertial pos="0.085 0 0" mass="1.8" diaginertia="0.002 0.010 0.010"/>
            <geom class="housing" name="housing3" size="0.045 0.04"/>
            <geom class="link" name="link3" fromto="0 0 0 0.2 0 0" size="0.028"/>
            <body name="payload" pos="0.2 0 -0.06">
              <!-- tool and payload: 1 kg, a 4 cm sphere of radius r, I = 2/5 m r² -->
              <inertial pos="0 0 0" mass="1.0" diaginertia="6.4e-4 6.4e-4 6.4e-4"/>
              <geom name="tool" type="cylinder" size="0.012 0.05" pos="0 0 0.02" rgba="0.6 0.6 0.65 1"/>
              <geom name="payload" type="sphere" size="0.04" pos="0 0 -0.03" rgba="0.2 0.5 0.8 1"/>
              <site name="end_effector" pos="0 0 0" size="0.01"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!--
    Joint-lock faults: one joint equality per joint, inactive by default. Switched on at run
    time (ftcontrol writes eq_data[0] = q − qpos0 first) it holds the joint at the angle it had.
  -->
  <equality>
    <joint name="lock_joint1" class="scara" joint1="joint1" active="false"/>
    <joint name="lock_joint2" class="scara" joint1="joint2" active="false"/>
    <joint name="lock_joint3" class="scara" joint1="joint3" active="false"/>
  </equality>

  <!--
    DC motor drives: current-controlled driver (input="ff": the command is motor torque
    [N·m]); the driver sets v = (R/K)·τ + K·ω, clamped at Vmax; the winding current lags with
    L/R; the torque is clamped at the drive's peak torque (saturation). gear = reduction N.
  -->
  <actuator>
    <dcmotor name="joint1" joint="joint1" gear="80" input="ff" resistance="0.8"
      motorconst="0.075 0.075" inductance="0.0012 0" saturation="0.42 0 0" controller="0 0 0 0 0 48"/>
    <dcmotor name="joint2" joint="joint2" gear="80" input="ff" resistance="1.1"
      motorconst="0.055 0.055" inductance="0.0011 0" saturation="0.30 0 0" controller="0 0 0 0 0 48"/>
    <dcmotor name="joint3" joint="joint3" gear="50" input="ff" resistance="2.0"
      motorconst="0.040 0.040" inductance="0.0016 0" saturation="0.16 0 0" controller="0 0 0 0 0 48"/>
  </actuator>

  <sensor>
    <jointpos name="joint1_pos" joint="joint1"/>
    <jointpos name="joint2_pos" joint="joint2"/>
    <jointpos name="joint3_pos" joint="joint3"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0.2 1.3 -1.0"/>
  </keyframe>
</mujoco>
