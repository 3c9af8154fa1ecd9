"""MujocoCamera: a simulated RGB-D camera rendered offscreen from a named MJCF camera.

Frames are produced on demand: a read (``read``/``read_latest``) renders a new
frame from the current simulation state when simulation time advanced by at
least 1/fps since the previous frame, and otherwise produces nothing, so a
camera whose simulation does not move times out on ``read``. The frame is
stamped with the simulation time of the state it shows.

Intrinsics follow from the camera's vertical field of view (square pixels);
``T_base_camera`` is in the optical convention (x right, y down, z forward).
Depth is metres along the optical axis, 0 where nothing is within
``max_depth``.
"""

from __future__ import annotations

import drivers.mujoco  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

import math
import threading
from typing import ClassVar


from drivers.mujoco.config import MujocoCameraConfig
from drivers.mujoco.render import OffscreenRenderer, SimState
from drivers.mujoco.sim import MujocoSimulation, SimClock, acquire, release
from lag_hw.clock import Clock
from lag_hw.errors import ConfigurationError, DeviceNotConnectedError
from lag_hw.geometry import invert
from lag_hw.interfaces import RGBDCamera
from lag_hw.types import CameraIntrinsics, RGBDFrame


def intrinsics_from_fovy(fovy_deg: float, width: int, height: int) -> CameraIntrinsics:
    """Pinhole intrinsics of a MuJoCo perspective camera: square pixels, principal point at the image centre.

    fy = (H / 2) / tan(fovy / 2) = fx; cx = (W - 1) / 2, cy = (H - 1) / 2 (pixel centres at integer indices).
    """
    f = 0.5 * height / math.tan(math.radians(fovy_deg) / 2.0)
    return CameraIntrinsics(fx=f, fy=f, cx=(width - 1) / 2.0, cy=(height - 1) / 2.0, width=width, height=height)


class MujocoCamera(RGBDCamera):
    """Simulated RGB-D camera (default: ``scene_camera`` of the shipped scene, 320x240 at 20 Hz).

    ``clock`` is not used: every MuJoCo device reads simulation time.
    """

    config_model: ClassVar[type[MujocoCameraConfig]] = MujocoCameraConfig
    config: MujocoCameraConfig
    default_timeout = 2.0

    def __init__(self, config: MujocoCameraConfig | None = None, clock: Clock | None = None) -> None:
        super().__init__(config, None)
        self.clock = SimClock()
        self._sim: MujocoSimulation | None = None
        self._renderer: OffscreenRenderer | None = None
        self._render_lock = threading.Lock()
        self._last_t: float | None = None
        self._frames = 0
        self._cam = self._base = 0
        self.intrinsics: CameraIntrinsics | None = None

    @property
    def sim(self) -> MujocoSimulation:
        if self._sim is None:
            raise DeviceNotConnectedError(f"{self.name} is not connected; call connect() first")
        return self._sim

    @property
    def period(self) -> float:
        """Minimum simulation time (s) between two frames, 1 / fps."""
        return 1.0 / self.config.fps

    def frame_due(self) -> bool:
        """True when the next read renders a new frame (simulation time advanced by >= 1/fps, or none yet)."""
        sim, last = self._sim, self._last_t
        return sim is not None and (last is None or sim.time - last >= self.period - 1e-9)

    def _connect(self) -> None:
        cfg = self.config
        sim = acquire(cfg, f"camera ({self.name})")
        try:
            cam = sim.id_of("camera", cfg.camera)
            base = sim.id_of("body", cfg.base_body)
            if int(sim.model.cam_projection[cam]) != 0:
                raise ConfigurationError(f"camera {cfg.camera!r} is orthographic; only perspective cameras are supported")
            intr = intrinsics_from_fovy(float(sim.model.cam_fovy[cam]), cfg.width, cfg.height)
            renderer = OffscreenRenderer(sim.model, cfg.width, cfg.height, cfg.render_timeout)
        except BaseException:
            release(sim)
            raise
        self._sim, self._renderer, self._cam, self._base, self.intrinsics = sim, renderer, cam, base, intr
        self._last_t, self._frames = None, 0
        self.clock.sim = sim

    def _close(self) -> None:
        with self._render_lock:
            renderer, sim = self._renderer, self._sim
            self._renderer, self._sim = None, None
            self.clock.sim = None
            self._samples.clear()
            try:
                if renderer is not None:
                    renderer.close()
            finally:
                if sim is not None:
                    release(sim)

    def _before_read(self) -> None:
        with self._render_lock:
            sim, renderer = self._sim, self._renderer
            if sim is None or renderer is None:
                return
            with sim.lock:
                t = sim.time
                if not self.frame_due():
                    return
                state = SimState.capture(sim.data)
            view = renderer.render(state, self._cam, self._base, self.config.max_depth)
            self._last_t = t
            self._frames += 1
            self._publish(RGBDFrame(t=t, rgb=view.rgb, depth=view.depth, intrinsics=self.intrinsics,
                                    T_base_camera=invert(view.T_world_base) @ view.T_world_camera,
                                    camera=self.config.camera, frame_index=self._frames))
