<!-- A serial arm that is NOT planar (joint 2 and 3 pitch about y, gravity acts on them),
     with off-axis centres of mass: the hand-derived equations do not apply, Pinocchio's do. -->
<mujoco model="spatial_3dof">
  <compiler angle="radian"/>
  <option timestep="0.001"/>
  <worldbody>
    <body name="l1" pos="0 0 0.3">
      <joint name="j1" type="hinge" axis="0 0 1" armature="0.05" damping="0.1"/>
      <inertial pos="0.02 0.01 0.1" mass="3" diaginertia="0.02 0.03 0.01"/>
      <body name="l2" pos="0 0 0.2">
        <joint name="j2" type="hinge" axis="0 1 0" armature="0.03" damping="0.05"/>
        <inertial pos="0.15 0.01 0" mass="2" fullinertia="0.0075 0.019 0.0176 -0.0036 0.0055 0.0016"/>
        <body name="l3" pos="0.3 0 0">
          <joint name="j3" type="hinge" axis="0 1 0" armature="0.01"/>
          <inertial pos="0.1 0 0.01" mass="1" diaginertia="0.001 0.006 0.006"/>
          <site name="end_effector" pos="0.2 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="j1"/><motor joint="j2"/><motor joint="j3"/>
  </actuator>
</mujoco>
