<mujoco model="plain_4dof">
  <!--
  A plain 4-axis arm, written as model collections ship arm files: position actuators
  (force-limited), a two-finger gripper whose slide fingers a tendon and an equality couple,
  a free box on the floor, a grip site and a keyframe; no drives, no encoders, no lock
  equalities, no end_effector site. ftcontrol equips it when a scenario loads it
  (scenarios/plain_4dof_nominal.toml, [equip] tool = "grip"; ftcontrol/equip.py): the chain
  is shoulder_pan, shoulder_lift, elbow, wrist; the fingers are welded to the last link, the
  box, tendon, equality and gripper actuator removed. See README.md.

  The kinematics and masses are those of tests/test_equip.py's PLAIN arm, but for the wrist:
  a pitch (about y, like the shoulder and elbow) rather than a roll about the link, so that
  every joint moves the grip point (one joint to spare for a 3D position task).
  No scene.xml on purpose: this folder is not a bundled (equipped) model, see README.md.
  -->
  <compiler angle="radian"/>
  <option timestep="0.001" integrator="implicitfast"/>
  <default>
    <geom contype="0" conaffinity="0" density="0" rgba="0.7 0.7 0.75 1"/>
  </default>
  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.1" rgba="0.2 0.3 0.4 1"/>
    <body name="base" pos="0 0 0.1">
      <geom name="base" type="cylinder" size="0.08 0.1" pos="0 0 0.1"/>
      <body name="l1" pos="0 0 0.2">
        <joint name="shoulder_pan" axis="0 0 1" range="-3 3"/>
        <inertial pos="0 0 0.05" mass="3" diaginertia="0.02 0.02 0.01"/>
        <geom name="l1" type="capsule" fromto="0 0 0 0 0 0.1" size="0.06"/>
        <body name="l2" pos="0 0 0.1">
          <joint name="shoulder_lift" axis="0 1 0" range="-2 2"/>
          <inertial pos="0.15 0 0" mass="2.5" diaginertia="0.005 0.03 0.03"/>
          <geom name="l2" type="capsule" fromto="0 0 0 0.3 0 0" size="0.05"/>
          <body name="l3" pos="0.3 0 0">
            <joint name="elbow" axis="0 1 0" range="-2.5 2.5"/>
            <inertial pos="0.12 0 0" mass="1.5" diaginertia="0.002 0.015 0.015"/>
            <geom name="l3" type="capsule" fromto="0 0 0 0.25 0 0" size="0.04"/>
            <body name="l4" pos="0.25 0 0">
              <joint name="wrist" axis="0 1 0" range="-2 2"/>
              <inertial pos="0.03 0 0" mass="0.6" diaginertia="0.001 0.001 0.001"/>
              <geom name="l4" type="capsule" fromto="0 0 0 0.08 0 0" size="0.035"/>
              <site name="grip" pos="0.12 0 0" size="0.01"/>
              <body name="finger_a" pos="0.08 0.02 0">
                <joint name="finger_a" type="slide" axis="0 1 0" range="0 0.04"/>
                <inertial pos="0.02 0 0" mass="0.1" diaginertia="1e-5 1e-5 1e-5"/>
                <geom name="finger_a" type="box" size="0.02 0.005 0.01" pos="0.02 0 0"/>
              </body>
              <body name="finger_b" pos="0.08 -0.02 0">
                <joint name="finger_b" type="slide" axis="0 -1 0" range="0 0.04"/>
                <inertial pos="0.02 0 0" mass="0.1" diaginertia="1e-5 1e-5 1e-5"/>
                <geom name="finger_b" type="box" size="0.02 0.005 0.01" pos="0.02 0 0"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="box" pos="0.5 0 0.05">
      <freejoint/>
      <inertial pos="0 0 0" mass="0.2" diaginertia="1e-4 1e-4 1e-4"/>
      <geom name="box" type="box" size="0.03 0.03 0.03" rgba="0.8 0.4 0.2 1"/>
    </body>
  </worldbody>
  <tendon>
    <fixed name="fingers">
      <joint joint="finger_a" coef="1"/><joint joint="finger_b" coef="-1"/>
    </fixed>
  </tendon>
  <equality><joint name="mirror" joint1="finger_a" joint2="finger_b"/></equality>
  <actuator>
    <position name="a1" joint="shoulder_pan" kp="500" forcerange="-60 60"/>
    <position name="a2" joint="shoulder_lift" kp="500" forcerange="-60 60"/>
    <position name="a3" joint="elbow" kp="300" forcerange="-30 30"/>
    <position name="a4" joint="wrist" kp="50" gear="2" forcerange="-4 4"/>
    <position name="grip" tendon="fingers" kp="20"/>
  </actuator>
  <keyframe><key name="home" qpos="0 0.3 0.8 0 0 0  0.5 0 0.05 1 0 0 0"/></keyframe>
</mujoco>
