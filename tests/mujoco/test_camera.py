"""The simulated RGB-D camera: metric depth, intrinsics, extrinsics, point clouds, frame production."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.mujoco.arm import MujocoArm
from drivers.mujoco.camera import MujocoCamera, intrinsics_from_fovy
from drivers.mujoco.config import MujocoArmConfig, MujocoCameraConfig
from lag_hw.pointcloud import colored_points, depth_to_points
from lag_hw.errors import ConfigurationError, DeviceNotConnectedError, DeviceTimeoutError
from lag_hw.geometry import invert, transform_points

PLANE_Z = 0.0
CAM_HEIGHT = 0.8

#: a floor box (top face z = 0), a red marker block and two cameras: one straight down, one tilted
PLANE_SCENE = f"""
<mujoco>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <body name="base" pos="0 0 0"/>
    <geom name="floor" type="box" pos="0 0 -0.05" size="5 5 0.05" rgba="0.5 0.5 0.5 1"/>
    <geom name="marker" type="box" pos="0.15 0.1 0.005" size="0.02 0.02 0.005" rgba="1 0 0 1"/>
    <camera name="down" pos="0 0 {CAM_HEIGHT}" xyaxes="1 0 0 0 1 0" fovy="60"/>
    <camera name="tilted" pos="-0.6 0 0.8" xyaxes="0 -1 0 0.6 0 0.8" fovy="45"/>
    <camera name="ortho" pos="0 0 1" projection="orthographic" fovy="1"/>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def scene_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("scene") / "plane.xml"
    p.write_text(PLANE_SCENE)
    return p


@pytest.fixture(scope="module")
def down(scene_path):
    cfg = MujocoCameraConfig(sim="cam-down", model=scene_path, camera="down", base_body="base",
                             width=160, height=120, fps=20)
    with MujocoCamera(cfg) as cam:
        yield cam


@pytest.fixture(scope="module")
def tilted(scene_path):
    cfg = MujocoCameraConfig(sim="cam-tilted", model=scene_path, camera="tilted", base_body="base",
                             width=201, height=151)  # odd: the principal point is a pixel centre
    with MujocoCamera(cfg) as cam:
        yield cam


def _fresh(cam: MujocoCamera):
    cam.sim.step(int(round(cam.period / cam.sim.control_dt)))
    return cam.read()


def test_depth_of_a_plane_at_a_known_distance_within_1_mm(down):
    f = _fresh(down)
    assert f.depth.dtype == np.float32 and f.depth.shape == (120, 160)
    k = down.intrinsics
    v, u = np.mgrid[0:k.height, 0:k.width]
    # where each pixel's ray meets the plane, in the base frame (camera looks straight down, image y = -base y)
    x, y = (u - k.cx) / k.fx * CAM_HEIGHT, -(v - k.cy) / k.fy * CAM_HEIGHT
    near_marker = (np.abs(x - 0.15) < 0.03) & (np.abs(y - 0.1) < 0.03)
    assert np.max(np.abs(f.depth[~near_marker] - (CAM_HEIGHT - PLANE_Z))) < 1e-3
    # the marker's top face, 1 cm proud of the plane
    top = (np.abs(x - 0.15) < 0.015) & (np.abs(y - 0.1) < 0.015)
    assert top.sum() >= 9  # about (0.03 m * fx / 0.8 m)^2 = 15 pixels
    assert np.max(np.abs(f.depth[top] - (CAM_HEIGHT - 0.01))) < 1e-3


def test_intrinsics_follow_the_vertical_field_of_view(down):
    k = down.intrinsics
    f = 60 / math.tan(math.radians(30))  # (H / 2) / tan(fovy / 2) with H = 120, fovy = 60 deg
    assert k.fx == pytest.approx(f) and k.fy == pytest.approx(f)
    assert (k.cx, k.cy, k.width, k.height) == (79.5, 59.5, 160, 120)
    assert intrinsics_from_fovy(90.0, 4, 2).fy == pytest.approx(1.0)


def test_camera_pose_is_in_the_optical_convention(down):
    T = _fresh(down).T_base_camera
    np.testing.assert_allclose(T[:3, 3], [0, 0, CAM_HEIGHT], atol=1e-12)
    # MuJoCo camera looks down -z with x right, y up (here world +y); optical: z forward (world down), y down
    np.testing.assert_allclose(T[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)


def test_the_marker_appears_where_the_extrinsics_and_intrinsics_project_it(down, tilted):
    for cam in (down, tilted):
        f = _fresh(cam)
        p_cam = transform_points(invert(f.T_base_camera), [[0.15, 0.1, 0.01]])[0]
        u, v, _ = f.intrinsics.matrix() @ (p_cam / p_cam[2])
        r, g, b = f.rgb[int(round(v)), int(round(u))].astype(int)
        assert r > 150 and g < 80 and b < 80, (cam.config.camera, u, v, (r, g, b))


def test_point_cloud_of_a_tilted_plane_lies_on_the_plane(tilted):
    f = _fresh(tilted)
    P, rgb = colored_points(f, frame="base")
    np.testing.assert_array_equal(P, depth_to_points(f, frame="base"))
    red = (rgb[:, 0] > 150) & (rgb[:, 1] < 80)
    assert np.all(np.abs(P[red, :2] - [0.15, 0.1]) < 0.025)  # red points are on the marker
    plane = P[~red & ((np.abs(P[:, 0] - 0.15) > 0.025) | (np.abs(P[:, 1] - 0.1) > 0.025))]
    assert plane.shape[0] > 0.9 * f.depth.size
    assert np.max(np.abs(plane[:, 2] - PLANE_Z)) < 1e-3
    # the centre pixel's ray hits the plane where the optical axis meets it
    T = f.T_base_camera
    axis, origin = T[:3, 2], T[:3, 3]
    hit = origin + axis * (PLANE_Z - origin[2]) / axis[2]
    Pc = depth_to_points(f, frame="camera")
    centre = np.argmin(np.linalg.norm(Pc[:, :2], axis=1))
    assert Pc[centre, 0] == 0 and Pc[centre, 1] == 0
    np.testing.assert_allclose(P[centre], hit, atol=1e-3)
    # camera-frame points: z is the depth
    np.testing.assert_allclose(Pc[:, 2], f.depth[f.depth > 0], rtol=1e-6)
    with pytest.raises(ConfigurationError):
        depth_to_points(f, frame="world")


def test_no_frame_until_the_sim_advances_by_one_period(down):
    f1 = _fresh(down)
    with pytest.raises(DeviceTimeoutError):
        down.read(timeout=0.05)  # the simulation has not moved
    down.sim.step(int(round(down.period / down.sim.control_dt)) - 1)
    with pytest.raises(DeviceTimeoutError):
        down.read(timeout=0.05)  # moved, but less than 1 / fps
    down.sim.step(1)
    f2 = down.read(timeout=1.0)
    assert f2.t == pytest.approx(f1.t + down.period)
    assert f2.frame_index == f1.frame_index + 1
    assert f2.t == down.sim.time


def test_closed_camera_read_raises_not_connected(scene_path):
    cam = MujocoCamera(MujocoCameraConfig(sim="cam-closed", model=scene_path, camera="down", base_body="base",
                                          width=32, height=24))
    with pytest.raises(DeviceNotConnectedError):
        cam.read()
    with cam:
        cam.read()
    with pytest.raises(DeviceNotConnectedError):
        cam.read()


@pytest.mark.parametrize("options, match", [
    ({"camera": "nope"}, "valid choices: down, ortho, tilted"),
    ({"camera": "ortho"}, "orthographic"),
    ({"width": 1000}, "offscreen buffer 640x480"),
])
def test_bad_camera_settings_are_configuration_errors(scene_path, options, match):
    cfg = MujocoCameraConfig(sim="cam-bad", model=scene_path, base_body="base", **({"camera": "down"} | options))
    with pytest.raises(ConfigurationError, match=match):
        MujocoCamera(cfg).connect()


def test_scene_camera_of_the_shipped_scene_sees_the_table(sim_name):
    with MujocoArm(MujocoArmConfig(sim=sim_name)) as arm, MujocoCamera(MujocoCameraConfig(sim=sim_name)) as cam:
        f = cam.read()
        assert (f.intrinsics.width, f.intrinsics.height) == (320, 240)
        P = depth_to_points(f, frame="base", stride=4)
        on_table = (np.abs(P[:, 2]) < 2e-3) & (np.abs(P[:, 0] - 0.35) < 0.6) & (np.abs(P[:, 1]) < 0.55)
        assert on_table.mean() > 0.2
        arm.step(50)
        assert cam.read().t == pytest.approx(0.05)


def test_wrist_camera_looks_along_the_tool(sim_name):
    with MujocoArm(MujocoArmConfig(sim=sim_name)) as arm, \
            MujocoCamera(MujocoCameraConfig(sim=sim_name, camera="wrist_camera", width=32, height=24)) as cam:
        f = cam.read()
        tcp = arm.read_state().tcp
        np.testing.assert_allclose(f.T_base_camera[:3, 2], tcp.rotation[:, 2], atol=1e-9)
        # looking straight down at the table (z = 0): most pixels see it at the camera's height
        assert np.median(f.depth[f.depth > 0]) == pytest.approx(f.T_base_camera[2, 3], abs=2e-3)


def test_probe_rendering_reports_ok_with_egl():
    from drivers.mujoco.render import probe_rendering

    assert probe_rendering(64, 48).startswith("ok (egl, 64x48")


def test_importing_mujoco_first_gives_a_clear_error_not_a_gl_crash():
    import os
    import subprocess
    import sys

    code = ("import mujoco\nfrom lag_hw import make_device\nfrom lag_hw.errors import ConfigurationError\n"
            "try:\n    make_device('camera', 'mujoco', width=32, height=24).connect()\n"
            "except ConfigurationError as e:\n    print('CONFIG', e)\n")
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert "CONFIG mujoco was imported before MUJOCO_GL='egl' was set" in r.stdout, r.stdout + r.stderr
