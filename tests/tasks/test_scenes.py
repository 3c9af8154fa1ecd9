"""Task scenes: they load, share the default scene's work cell, start without penetration and stay at rest."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from drivers.mujoco import SCENE_XML
from drivers.mujoco.tasks import list_tasks, make_task
from drivers.mujoco.tasks.contacts import contacts_between, geom_distance
from lag_hw.geometry import invert, rotation_angle, transform_points

SHARED_GEOMS = ("floor", "table_top", "table_leg0", "table_leg1", "table_leg2", "table_leg3",
                "link0_c0", "tool_tip", "tool_shaft")


@pytest.mark.parametrize("name", list_tasks())
def test_scene_matches_the_default_work_cell(name):
    """Table, arm, scene camera and physics options identical to scene.xml (calibration carries over)."""
    ref = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    m = mujoco.MjModel.from_xml_path(str(make_task(name).scene_xml))
    assert m.opt.timestep == ref.opt.timestep and m.opt.integrator == ref.opt.integrator
    np.testing.assert_array_equal(m.opt.gravity, ref.opt.gravity)
    for g in SHARED_GEOMS:
        a, b = ref.geom(g), m.geom(g)
        for field in ("pos", "quat", "size", "friction", "contype", "conaffinity"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=f"{g}.{field}")
    for field in ("pos", "quat", "fovy"):
        np.testing.assert_array_equal(getattr(ref.camera("scene_camera"), field),
                                      getattr(m.camera("scene_camera"), field))
    assert m.nu == ref.nu == 7 and m.nkey == ref.nkey


def test_polish_scene_has_only_its_own_objects():
    m = mujoco.MjModel.from_xml_path(str(make_task("polish_curve").scene_xml))
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "box") == -1
    assert m.nmocap == 1


def _hold_at_rest(arm, seconds):
    for _ in range(int(round(seconds / arm.sim.control_dt))):
        arm.command_torque(arm.bias_torque())


@pytest.mark.parametrize("k", [0, 11, 19])
def test_flip_box_rests_on_the_table_for_two_seconds(flip, connect, k):
    arm = connect(flip)
    sim = arm.sim
    flip.apply(sim, flip.evaluation_placements()[k])
    box, table = sim.id_of("geom", "box_geom"), sim.id_of("geom", "table_top")
    assert 0.0 <= geom_distance(sim, box, table) < 2e-4          # no initial penetration, no drop
    T0, q0 = sim.body_transform("box"), arm.read_state().joints.q
    _hold_at_rest(arm, 2.0)
    T1 = sim.body_transform("box")
    assert np.linalg.norm(T1[:3, 3] - T0[:3, 3]) < 1e-3
    assert rotation_angle(T1[:3, :3] @ T0[:3, :3].T) < np.radians(0.5)
    assert np.abs(arm.read_state().joints.q - q0).max() < 1e-3   # arm held by gravity compensation
    m = flip.metrics(sim)
    assert not m.push and m.flip == 0.0 and m.resting and m.box_target_gap_m > 0.05
    arm_geoms = {i for i in range(sim.model.ngeom) if sim.model.geom_contype[i] == 2}
    assert not contacts_between(sim, arm_geoms, {box, sim.id_of("geom", "target_geom")})


@pytest.mark.parametrize("k", [0, 19])
def test_polish_surface_is_placed_and_untouched_at_rest(polish, connect, k):
    arm = connect(polish)
    sim = arm.sim
    p = polish.evaluation_placements()[k].pose("surface")
    polish.apply(sim, polish.evaluation_placements()[k])
    T = polish.object_pose(sim, "surface").matrix()
    np.testing.assert_allclose(T[:3, 3], [p.x, p.y, polish.axis_height], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3] @ [1, 0, 0], [np.cos(p.yaw), np.sin(p.yaw), 0], atol=1e-9)
    cells = polish.cell_positions(sim)
    assert cells.shape == (30, 3)
    crest = polish.radius(sim) + polish.axis_height
    assert np.all(cells[:, 2] > 0.02) and np.all(cells[:, 2] <= crest + 1e-3)
    pts, normals = polish.curve_path(sim, n=9)
    pts_b = transform_points(invert(T), pts)             # on the cylinder, in its y = 0 section
    np.testing.assert_allclose(np.hypot(pts_b[:, 0], pts_b[:, 2]), polish.radius(sim), atol=1e-9)
    np.testing.assert_allclose(pts_b[:, 1], 0.0, atol=1e-12)
    assert pts[4, 2] == pytest.approx(crest) and normals[4] == pytest.approx([0, 0, 1])
    _hold_at_rest(arm, 2.0)
    m = polish.metrics(sim)
    assert not m.contact and m.erased_cells == 0 and m.score == 0.0
    np.testing.assert_allclose(polish.object_pose(sim, "surface").matrix(), T)
