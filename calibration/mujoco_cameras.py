"""Camera calibration of the MuJoCo scene, taken from what the MuJoCo camera driver reports.

For each named camera a :class:`~drivers.mujoco.camera.MujocoCamera` is connected and
one frame is read: its intrinsics and ``T_base_camera`` are the calibration. A
camera attached to the world (or to the arm's base body) gets parent ``"base"``;
a camera on a moving body (the wrist camera on ``link7``) gets that body as parent
and ``T_parent_camera = T_base_parent^-1 T_base_camera`` at the same state.

Imported by ``lag-hw calibrate camera`` and the tests only (it imports ``drivers.mujoco``).
"""

from __future__ import annotations

import drivers.mujoco  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

from collections.abc import Sequence
from pathlib import Path

import mujoco

from calibration.cameras import BASE, CameraCalibration
from drivers.mujoco import SCENE_XML
from drivers.mujoco.camera import MujocoCamera
from drivers.mujoco.config import MujocoCameraConfig
from lag_hw.geometry import invert

#: the camera calibration file of the shipped simulated robot
SIM_CAMERAS = Path(__file__).resolve().parent / "sim_cameras.yaml"


def scene_camera_names(model_path: str | Path | None = None) -> list[str]:
    """Names of the cameras in an MJCF scene (default: the shipped scene), in model order."""
    m = mujoco.MjModel.from_xml_path(str(model_path or SCENE_XML))
    return [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(m.ncam)]


def sim_camera_calibration(config: MujocoCameraConfig) -> CameraCalibration:
    """Calibration of one simulated camera as its driver reports it (one rendered frame)."""
    with MujocoCamera(config) as cam:
        frame = cam.read()
        sim = cam.sim
        cid = sim.id_of("camera", config.camera)
        body_id = int(sim.model.cam_bodyid[cid])
        body = mujoco.mj_id2name(sim.model, mujoco.mjtObj.mjOBJ_BODY, body_id)
        T_world_base = sim.body_transform(config.base_body)
        if body_id == 0 or body == config.base_body:
            parent, T_parent_camera = BASE, frame.T_base_camera
        else:
            parent = body
            T_base_parent = invert(T_world_base) @ sim.body_transform(body)
            T_parent_camera = invert(T_base_parent) @ frame.T_base_camera
    k = frame.intrinsics
    return CameraCalibration(name=config.camera, width=k.width, height=k.height, fx=k.fx, fy=k.fy, cx=k.cx, cy=k.cy,
                             parent=parent, T_parent_camera=tuple(tuple(float(x) for x in row)
                                                                  for row in T_parent_camera))


def sim_camera_calibrations(cameras: Sequence[str] | None = None, width: int = 320, height: int = 240,
                            model: str | Path | None = None, sim: str = "calibrate-camera") -> list[CameraCalibration]:
    """Calibrations of the named cameras (default: every camera of the scene) at width x height px."""
    names = list(cameras) if cameras else scene_camera_names(model)
    return [sim_camera_calibration(MujocoCameraConfig(sim=sim, model=model, camera=n, width=width, height=height))
            for n in names]
