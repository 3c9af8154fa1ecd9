"""Videos of a simulation run without rendering inside the control loop.

:class:`StateRecorder` is a step listener that copies the renderable state (qpos,
mocap, time: a few microseconds) every ``1 / fps`` s of simulation time; the frames
are rendered afterwards by :func:`write_video` in an offscreen renderer of its own.
This keeps GL work and video encoding out of the 1 kHz loop.
"""

from __future__ import annotations

from pathlib import Path

from drivers.mujoco.render import OffscreenRenderer, SimState
from drivers.mujoco.sim import MujocoSimulation
from lag_hw.errors import ConfigurationError


def check_video_path(path: Path) -> Path:
    """An .mp4 path whose directory exists, else ConfigurationError."""
    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise ConfigurationError(f"--video must name an .mp4 file, got {str(path)!r}")
    if not path.parent.exists():
        raise ConfigurationError(f"directory {str(path.parent)!r} for --video does not exist")
    return path


class StateRecorder:
    """Collects :class:`SimState` snapshots at ``fps`` (simulation time) while attached to a simulation."""

    def __init__(self, sim: MujocoSimulation, fps: float = 20.0) -> None:
        if not fps > 0:
            raise ConfigurationError(f"video fps must be > 0, got {fps}")
        self.sim, self.period = sim, 1.0 / fps
        self.states: list[SimState] = []
        self._next = sim.time

    def __call__(self, sim: MujocoSimulation) -> None:
        if sim.time + 1e-9 >= self._next:
            self.states.append(SimState.capture(sim.data))
            self._next += self.period

    def __enter__(self) -> "StateRecorder":
        self.sim.add_step_listener(self)
        return self

    def __exit__(self, *exc: object) -> None:
        self.sim.remove_step_listener(self)


def write_video(sim: MujocoSimulation, states: list[SimState], path: Path, camera: str = "scene_camera",
                width: int = 320, height: int = 240, fps: float = 20.0) -> int:
    """Render ``states`` from ``camera`` into an H.264 mp4 at ``path``; returns the number of frames."""
    import imageio.v2 as imageio

    path = check_video_path(path)
    cam = sim.id_of("camera", camera)
    renderer = OffscreenRenderer(sim.model, width, height)
    writer = imageio.get_writer(str(path), fps=fps, codec="libx264", quality=7, macro_block_size=8,
                                ffmpeg_log_level="error")
    try:
        for state in states:
            writer.append_data(renderer.render(state, cam).rgb)
    finally:
        writer.close()
        renderer.close()
    return len(states)
