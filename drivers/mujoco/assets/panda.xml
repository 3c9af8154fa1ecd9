<!--
  7-DoF torque-controlled arm with Franka Emika Panda kinematics, for lag-hw.

  Kinematics: the public modified (Craig) DH table of the Panda,
    T_{i-1,i} = RotX(alpha_i) TransX(a_i) RotZ(q_i) TransZ(d_i)
    a     = [0, 0, 0, 0.0825, -0.0825, 0, 0.088]           (m)
    d     = [0.333, 0, 0.316, 0, 0.384, 0, 0]              (m)
    alpha = [0, -pi/2, pi/2, pi/2, -pi/2, pi/2, pi/2]       (rad)
    flange: d = 0.107 along link7 z.
  so body link_i sits at pos = (a_i, -sin(alpha_i) d_i, cos(alpha_i) d_i) with
  quat = RotX(alpha_i) = (cos(alpha_i/2), sin(alpha_i/2), 0, 0) in link_{i-1}, and
  joint_i turns about the body's z axis through its origin.

  Base frame = link0 = this model's world frame. Units SI.

  Physics content, kept deliberately simple so an analytical model (Pinocchio)
  matches MuJoCo exactly:
    * joints: NO damping, NO armature, NO frictionloss; range = Panda limits;
      actuatorfrcrange = motor ctrlrange = +-[87 87 87 87 12 12 12] N m.
    * motors: one per joint, gear 1 (ctrl is the joint torque in N m).
    * inertials: explicit mass / diaginertia per link (roughly the Panda's).
    * velocity limits (rad/s) in the custom numeric "dq_max" (MuJoCo has no
      joint velocity limit); Panda values [2.175 x4, 2.61 x3].
    * collision: capsules/cylinders/sphere. Arm geoms (contype 2, conaffinity 1)
      never collide with each other, only with the environment (contype 1,
      conaffinity 3).

  Tool chain below link7:
    site flange (0, 0, 0.107) in link7: the Panda flange (axes = link7 axes).
    F/T sensor housing (arm side, 0.25 kg, 35 mm thick) on link7, lumped into
                link7's inertial.
    body tool   (0, 0, 0.142) in link7, welded (no joint): the sensing plate of
                the F/T sensor and everything the sensor weighs: a ball-tipped
                pusher/polisher, 0.5 kg, centre of mass (0.008, -0.004, 0.045) m
                in the tool frame.
      site ft_sensor at the tool body origin (axes = flange axes): MuJoCo
                force/torque sensors "ft_force"/"ft_torque" measure the
                interaction between the tool body and its parent (flange),
                expressed in the site frame, torque about the site origin.
      site tcp  at the ball tip, (0, 0, 0.115) in tool (same axes).
  A wrist camera "wrist_camera" sits on link7 beside the sensor, looking along +z.

  Only ONE level of welded body below link7, on purpose: Pinocchio 4.1's MJCF
  parser places a site of a welded body nested two levels deep relative to the
  wrong frame (it drops the grandparent's offset).
-->
<mujoco model="lag_hw_panda">
  <compiler angle="radian" autolimits="true"/>

  <custom>
    <numeric name="dq_max" data="2.175 2.175 2.175 2.175 2.61 2.61 2.61"/>
    <numeric name="tool_mass" data="0.5"/>
  </custom>

  <default>
    <default class="arm">
      <joint type="hinge" axis="0 0 1" damping="0" armature="0" frictionloss="0"/>
      <geom contype="2" conaffinity="1" group="2" rgba="0.92 0.92 0.95 1" density="0"/>
      <motor ctrllimited="true"/>
      <default class="arm_dark">
        <geom rgba="0.25 0.25 0.28 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="link0" childclass="arm">
      <inertial pos="-0.041 0 0.05" mass="0.63" diaginertia="0.0031 0.0049 0.0047"/>
      <geom name="link0_c0" type="cylinder" pos="0 0 0.04" size="0.09 0.04" class="arm_dark"/>
      <geom name="link0_c1" type="capsule" fromto="0 0 0.08 0 0 0.13" size="0.065"/>

      <body name="link1" pos="0 0 0.333">
        <inertial pos="0.0039 0.0021 -0.0476" mass="4.97" diaginertia="0.0332 0.0333 0.0123"/>
        <joint name="joint1" range="-2.8973 2.8973" actuatorfrcrange="-87 87"/>
        <geom name="link1_c0" type="capsule" fromto="0 0 -0.19 0 0 -0.02" size="0.06"/>

        <body name="link2" quat="0.7071067811865476 -0.7071067811865476 0 0">
          <inertial pos="-0.0031 -0.0287 0.0035" mass="0.647" diaginertia="0.0080 0.0281 0.0260"/>
          <joint name="joint2" range="-1.7628 1.7628" actuatorfrcrange="-87 87"/>
          <geom name="link2_c0" type="capsule" fromto="0 0 -0.06 0 0 0.06" size="0.06"/>
          <geom name="link2_c1" type="capsule" fromto="0 0 0 0 -0.2 0" size="0.06"/>

          <body name="link3" pos="0 -0.316 0" quat="0.7071067811865476 0.7071067811865476 0 0">
            <inertial pos="0.0275 0.0393 -0.0665" mass="3.229" diaginertia="0.0372 0.0362 0.0108"/>
            <joint name="joint3" range="-2.8973 2.8973" actuatorfrcrange="-87 87"/>
            <geom name="link3_c0" type="capsule" fromto="0 0 -0.12 0 0 -0.03" size="0.06"/>
            <geom name="link3_c1" type="capsule" fromto="0 0 0 0.0825 0 0" size="0.055"/>

            <body name="link4" pos="0.0825 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
              <inertial pos="-0.0532 0.1044 0.0275" mass="3.588" diaginertia="0.0259 0.0196 0.0283"/>
              <joint name="joint4" range="-3.0718 -0.0698" actuatorfrcrange="-87 87"/>
              <geom name="link4_c0" type="capsule" fromto="0 0 -0.055 0 0 0.055" size="0.055" class="arm_dark"/>
              <geom name="link4_c1" type="capsule" fromto="0 0 0 -0.0825 0.12 0" size="0.055"/>

              <body name="link5" pos="-0.0825 0.384 0" quat="0.7071067811865476 -0.7071067811865476 0 0">
                <inertial pos="-0.012 0.0411 -0.0384" mass="1.226" diaginertia="0.0355 0.0295 0.0086"/>
                <joint name="joint5" range="-2.8973 2.8973" actuatorfrcrange="-12 12"/>
                <geom name="link5_c0" type="capsule" fromto="0 0 -0.26 0 0 -0.05" size="0.05"/>
                <geom name="link5_c1" type="capsule" fromto="0 0.05 -0.03 0 0.05 0" size="0.04"/>

                <body name="link6" quat="0.7071067811865476 0.7071067811865476 0 0">
                  <inertial pos="0.0601 -0.0141 -0.0105" mass="1.667" diaginertia="0.0020 0.0044 0.0054"/>
                  <joint name="joint6" range="-0.0175 3.7525" actuatorfrcrange="-12 12"/>
                  <geom name="link6_c0" type="capsule" fromto="0 0 -0.04 0 0 0.04" size="0.05" class="arm_dark"/>
                  <geom name="link6_c1" type="capsule" fromto="0 0 0 0.088 0 0" size="0.045"/>

                  <body name="link7" pos="0.088 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
                    <!-- link7 + F/T sensor housing (arm side, 0.25 kg at z 0.1245) lumped in one inertial -->
                    <inertial pos="0.0078 -0.0032 0.0776" mass="0.986" diaginertia="0.0135 0.0110 0.0050"/>
                    <joint name="joint7" range="-2.8973 2.8973" actuatorfrcrange="-12 12"/>
                    <geom name="link7_c0" type="capsule" fromto="0 0 -0.02 0 0 0.08" size="0.045"/>
                    <site name="flange" pos="0 0 0.107" size="0.01" rgba="0 0 1 1" group="3"/>
                    <geom name="ft_housing" type="cylinder" pos="0 0 0.1245" size="0.04 0.0175" class="arm_dark"/>
                    <camera name="wrist_camera" pos="0.065 0 0.117" xyaxes="1 0 0 0 -1 0" fovy="70"/>

                    <body name="tool" pos="0 0 0.142">
                      <inertial pos="0.008 -0.004 0.045" mass="0.5" diaginertia="0.0009 0.0009 0.0002"/>
                      <site name="ft_sensor" pos="0 0 0" size="0.01" rgba="1 0.5 0 1" group="3"/>
                      <geom name="tool_plate" type="cylinder" pos="0 0 0.005" size="0.035 0.005" class="arm_dark"/>
                      <geom name="tool_shaft" type="capsule" fromto="0 0 0.01 0 0 0.09" size="0.015"/>
                      <geom name="tool_tip" type="sphere" pos="0 0 0.1" size="0.015" rgba="0.85 0.45 0.15 1"
                            friction="0.8 0.02 0.001"/>
                      <site name="tcp" pos="0 0 0.115" size="0.005" rgba="0 1 0 1" group="3"/>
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
    <motor name="motor1" joint="joint1" gear="1" ctrlrange="-87 87" class="arm"/>
    <motor name="motor2" joint="joint2" gear="1" ctrlrange="-87 87" class="arm"/>
    <motor name="motor3" joint="joint3" gear="1" ctrlrange="-87 87" class="arm"/>
    <motor name="motor4" joint="joint4" gear="1" ctrlrange="-87 87" class="arm"/>
    <motor name="motor5" joint="joint5" gear="1" ctrlrange="-12 12" class="arm"/>
    <motor name="motor6" joint="joint6" gear="1" ctrlrange="-12 12" class="arm"/>
    <motor name="motor7" joint="joint7" gear="1" ctrlrange="-12 12" class="arm"/>
  </actuator>

  <sensor>
    <force name="ft_force" site="ft_sensor"/>
    <torque name="ft_torque" site="ft_sensor"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0 -0.785398 0 -2.356194 0 1.570796 0.785398"
         ctrl="0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
