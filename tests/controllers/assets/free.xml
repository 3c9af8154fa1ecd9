<!--
  Controller test scene: the shipped arm (panda.xml) alone, in free space.

  Physics timestep 1 ms = the controller's period (one physics step per control tick),
  the same integrator as the shipped scene.xml. The include path is relative to this file.
-->
<mujoco model="lag_hw_controller_free">
  <include file="../../../drivers/mujoco/assets/panda.xml"/>

  <option timestep="0.001" integrator="implicitfast"/>
</mujoco>
