<!--
  Controller test scene: the shipped arm (panda.xml) and a rigid, frictionless vertical wall.

  The wall's face is the plane x = 0.337 m (base frame), 3 cm in front of the TCP at the
  "home" keyframe (0.3069, 0, 0.4403); it spans heights 0.39 .. 0.50 m, below the arm's
  links, so only the tool's ball tip (radius 15 mm) can touch it. condim 1: normal force only.

  Physics timestep 1 ms = the controller's period (one physics step per control tick).
  The include path is relative to this file's directory.
-->
<mujoco model="lag_hw_controller_wall">
  <include file="../../../drivers/mujoco/assets/panda.xml"/>

  <option timestep="0.001" integrator="implicitfast"/>

  <worldbody>
    <body name="wall" pos="0.387 0 0.445">
      <geom name="wall_geom" type="box" size="0.05 0.6 0.055" contype="1" conaffinity="3"
            friction="0 0 0" condim="1"/>
    </body>
  </worldbody>
</mujoco>
