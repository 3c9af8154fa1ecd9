<!--
  The work cell every task scene shares: the arm of ../../assets/panda.xml on the
  table of ../../assets/scene.xml, with the same lights, cameras and physics
  options, but WITHOUT scene.xml's free box (each task adds its own objects).

  Kept identical to scene.xml on purpose (tests/tasks/test_scenes.py checks the
  table, scene_camera and options against it), so camera calibration and
  controller settings carry over from the default scene.

  Include paths: MuJoCo 4 resolves an <include> relative to the directory of
  the file that contains it, so a task scene in this folder includes
  "workcell.xml", and this file includes "../../assets/panda.xml".

  Contact groups (as in scene.xml / panda.xml): environment geoms contype 1,
  conaffinity 3 (they touch each other and the arm); arm geoms contype 2,
  conaffinity 1. A geom with contype 0, conaffinity 2 touches the arm only.
-->
<mujoco model="lag_hw_workcell">
  <include file="../../assets/panda.xml"/>

  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>

  <statistic center="0.4 0 0.3" extent="1.0"/>

  <visual>
    <headlight diffuse="0.5 0.5 0.5" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global offwidth="1280" offheight="960"/>
    <map znear="0.01" zfar="50"/>
  </visual>

  <asset>
    <texture name="floor_tex" type="2d" builtin="checker" rgb1="0.30 0.32 0.35" rgb2="0.22 0.24 0.27"
             width="256" height="256"/>
    <material name="floor_mat" texture="floor_tex" texrepeat="8 8" reflectance="0"/>
    <texture name="table_tex" type="2d" builtin="flat" rgb1="0.55 0.42 0.30" width="64" height="64"/>
    <material name="table_mat" texture="table_tex" reflectance="0"/>
  </asset>

  <default>
    <default class="env">
      <geom contype="1" conaffinity="3" condim="3" friction="0.8 0.01 0.001"/>
    </default>
  </default>

  <worldbody>
    <light name="key" pos="0.8 -0.6 2.0" dir="-0.3 0.3 -1" diffuse="0.7 0.7 0.7" castshadow="false"/>
    <light name="fill" pos="-0.5 0.8 1.8" dir="0.3 -0.4 -1" diffuse="0.3 0.3 0.3" castshadow="false"/>

    <geom name="floor" type="plane" pos="0 0 -0.75" size="3 3 0.05" material="floor_mat" class="env"/>

    <body name="table">
      <geom name="table_top" type="box" pos="0.35 0 -0.025" size="0.65 0.6 0.025" material="table_mat"
            class="env"/>
      <geom name="table_leg0" type="box" pos="0.95 0.55 -0.4" size="0.03 0.03 0.35" rgba="0.3 0.3 0.3 1"
            class="env"/>
      <geom name="table_leg1" type="box" pos="0.95 -0.55 -0.4" size="0.03 0.03 0.35" rgba="0.3 0.3 0.3 1"
            class="env"/>
      <geom name="table_leg2" type="box" pos="-0.25 0.55 -0.4" size="0.03 0.03 0.35" rgba="0.3 0.3 0.3 1"
            class="env"/>
      <geom name="table_leg3" type="box" pos="-0.25 -0.55 -0.4" size="0.03 0.03 0.35" rgba="0.3 0.3 0.3 1"
            class="env"/>
    </body>

    <!-- front-left of the robot, 1 m up, looking at (0.3, 0, 0.3) -->
    <camera name="scene_camera" pos="1.3 1.0 1.0" xyaxes="-1 1 0 -0.7 -0.7 2" fovy="58"/>
  </worldbody>
</mujoco>
