<!--
  Flip task scene: push a small box across the table until it meets a fixed
  target block, then tip it over the block's edge using the contact.

  box     free body, 5 x 7 x 6 cm (x, y, z), 0.15 kg, uniform inertia. Its geom
          has priority 1, so its friction (0.4) governs every contact it makes
          (table, target, tool): pushing it at a height h < L / (2 mu) = 6.25 cm
          (above its 6 cm height) cannot tip it over on the open table.
  target  fixed block (part of the world), a 1.5 cm high step whose near face is
          the plane x = 0.60 m, 8 cm deep, 36 cm wide. Pushed LOW (contact below
          1.5 cm) the box just stops at it; pushed HIGH (contact at height h above
          the step) it pivots about the step's top edge once the push exceeds
          m g (L / 2) / (h - 0.015) (about 1.1 N at h = 5 cm); past about 59 degrees
          (its centre of mass, 1.5 cm above the edge and 2.5 cm behind it, is then
          over the edge) it falls onto the step rotated by 90 degrees. So the task
          has two stages a policy must tell apart by the contact: push low until
          the box meets the target, then push high and follow through to flip it.

  The box pose is randomized by the task (drivers/mujoco/tasks/flip.py).
-->
<mujoco model="lag_hw_task_flip">
  <include file="workcell.xml"/>

  <worldbody>
    <body name="target" pos="0.64 0 0.0075">
      <geom name="target_geom" type="box" size="0.04 0.18 0.0075" rgba="0.35 0.55 0.35 1" class="env"/>
    </body>

    <body name="box" pos="0.45 0 0.0301">
      <freejoint name="box_free"/>
      <inertial pos="0 0 0" mass="0.15" diaginertia="0.000106 0.000076 0.000092"/>
      <geom name="box_geom" type="box" size="0.025 0.035 0.03" rgba="0.55 0.35 0.75 1" class="env"
            friction="0.4 0.01 0.001" priority="1"/>
    </body>
  </worldbody>
</mujoco>
