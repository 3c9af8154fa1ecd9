<!--
  Flip task scene: push a small box across the table until it meets a fixed
  target block, then tip it over the block's edge using the contact.

  box     free body, 5 x 7 x 7 cm (x, y, z), 0.15 kg, uniform inertia. Its geom
          has priority 1, so its friction (0.4) governs every contact it makes
          (table, target, tool): pushing it at a height h < L / (2 mu) = 6.25 cm
          cannot tip it over on the open table.
  target  fixed block (part of the world), a 2 cm high step whose near face is
          the plane x = 0.60 m, 8 cm deep, 36 cm wide.
          Pushed LOW (the ball tip on the table: contact at its centre, at most
          about 1.8 cm up, below the step's edge) the box only stops at the step,
          however hard the push. Pushed HIGH (contact at height h above the
          2 cm edge) it pivots about the step's edge once the push exceeds
          m g (L / 2) / (h - 0.02) (about 1.1 N at h = 5.5 cm); past about 59 deg
          its centre of mass (1.5 cm above the edge, 2.5 cm behind it) is over the
          edge and it falls onto the step, rotated by 90 deg. So the task has two
          stages a policy must tell apart by the contact: push low until the box
          meets the target, then push high and follow through to flip it.

  The box pose is randomized by the task (drivers/mujoco/tasks/flip.py).
-->
<mujoco model="lag_hw_task_flip">
  <include file="workcell.xml"/>

  <worldbody>
    <body name="target" pos="0.64 0 0.01">
      <geom name="target_geom" type="box" size="0.04 0.18 0.01" rgba="0.35 0.55 0.35 1" class="env"/>
    </body>

    <body name="box" pos="0.45 0 0.0351">
      <freejoint name="box_free"/>
      <inertial pos="0 0 0" mass="0.15" diaginertia="0.0001225 0.0000925 0.0000925"/>
      <geom name="box_geom" type="box" size="0.025 0.035 0.035" rgba="0.55 0.35 0.75 1" class="env"
            friction="0.4 0.01 0.001" priority="1"/>
    </body>
  </worldbody>
</mujoco>
