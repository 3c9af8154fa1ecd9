"""The scripted simulation demo behind ``lag-hw run --backend mujoco``.

Until the impedance controller is wired in, the simulated robot holds its start
pose under gravity compensation with a joint PD law,
``tau = bias(q, dq) + K (q_ref - q) - D dq``, while ``q_ref`` traces a short,
smooth scripted motion (a few joints swing sinusoidally, ramped in and out).
The arm runs in lockstep (one control period per command); with ``realtime``
the loop is paced to the wall clock, otherwise it runs as fast as it can.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from drivers.mujoco.arm import MujocoArm
from drivers.mujoco.camera import MujocoCamera
from lag_hw.clock import MonotonicClock
from lag_hw.config import SystemConfig
from lag_hw.errors import ConfigurationError
from lag_hw.executors import sleep_until
from lag_hw.runtime import Robot

#: joint stiffness (N m/rad), Panda joint-impedance defaults (franka_ros)
JOINT_K = np.array([600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0])
#: scripted swing amplitude per joint (rad) and period (s)
SWING_AMPLITUDE = np.array([0.35, 0.15, 0.0, 0.25, 0.0, 0.2, 0.5])
SWING_PERIOD = 4.0


@dataclass(frozen=True)
class DemoSummary:
    """What a demo run did. Times in s, forces in N, joint error in rad."""

    duration_s: float
    sim_time_s: float
    wall_time_s: float
    real_time_factor: float
    control_steps: int
    ft_samples: int
    ft_force_min: tuple[float, float, float] | None
    ft_force_max: tuple[float, float, float] | None
    ft_force_norm_range: tuple[float, float] | None
    max_tracking_error_rad: float
    video_path: str | None
    video_frames: int

    def lines(self) -> list[str]:
        fmt = lambda v: "[" + ", ".join(f"{x:+.2f}" for x in v) + "]"  # noqa: E731
        out = [
            f"duration        {self.duration_s:.3f} s requested, {self.sim_time_s:.3f} s simulated "
            f"({self.control_steps} control steps)",
            f"wall time       {self.wall_time_s:.3f} s (real-time factor {self.real_time_factor:.2f}x)",
            f"tracking error  max {self.max_tracking_error_rad * 1e3:.2f} mrad",
        ]
        if self.ft_force_min is not None:
            lo, hi = self.ft_force_norm_range
            out.append(f"F/T force       min {fmt(self.ft_force_min)} N, max {fmt(self.ft_force_max)} N, "
                       f"|F| {lo:.2f}..{hi:.2f} N ({self.ft_samples} samples)")
        else:
            out.append("F/T force       (no F/T sensor configured)")
        if self.video_path is not None:
            out.append(f"video           {self.video_path} ({self.video_frames} frames)")
        return out

    def as_dict(self) -> dict:
        return asdict(self)


def _check_backend(config: SystemConfig) -> None:
    r = config.robot
    for kind in ("arm", "ft", "camera"):
        spec = getattr(r, kind)
        if spec is not None and spec.driver != "mujoco":
            raise ConfigurationError(f"--backend mujoco needs MuJoCo devices; robot.{kind}.driver is "
                                     f"{spec.driver!r} (set it to 'mujoco' or remove the section)")


def scripted_reference(q0: np.ndarray, t: float, duration: float, phase: np.ndarray) -> np.ndarray:
    """Joint reference (n,) rad at time t (s): q0 plus sinusoidal swings, eased in and out over 1 s."""
    ramp = min(1.0, t, max(0.0, duration - t))
    s = 0.5 - 0.5 * math.cos(math.pi * ramp)
    return q0 + s * SWING_AMPLITUDE[: q0.size] * np.sin(2.0 * math.pi * t / SWING_PERIOD + phase[: q0.size])


def run_demo(config: SystemConfig, duration: float = 10.0, video: Path | None = None,
             realtime: bool = False) -> DemoSummary:
    """Run the scripted hold-and-move demo for ``duration`` s of simulation time."""
    if not (duration > 0 and math.isfinite(duration)):
        raise ConfigurationError(f"duration must be a positive number of seconds, got {duration}")
    _check_backend(config)
    if video is not None and config.robot.camera is None:
        raise ConfigurationError("--video needs a camera; the config has robot.camera: null")
    rng = np.random.default_rng(config.seed)
    phase = rng.uniform(-0.5, 0.5, 7)
    robot = Robot.from_config(config.robot)
    arm = robot.arm
    if not isinstance(arm, MujocoArm) or not (robot.camera is None or isinstance(robot.camera, MujocoCamera)):
        raise ConfigurationError("the demo needs the MuJoCo arm and camera drivers")
    writer = None
    frames = 0
    with robot:
        if not arm.config.step_on_command:
            raise ConfigurationError("the demo needs the arm's step_on_command: true")
        dt = arm.sim.control_dt
        n = arm.dof
        q0 = arm.read_state().joints.q.copy()
        K = JOINT_K[:n] if n <= JOINT_K.size else np.full(n, 100.0)
        D = 2.0 * np.sqrt(K * np.diag(arm.mass_matrix()))  # critically damped per joint at the start pose
        if video is not None:
            writer = _open_video(video, robot.camera)
        steps = int(round(duration / dt))
        f_min = np.full(3, np.inf)
        f_max = np.full(3, -np.inf)
        norm_lo, norm_hi, ft_samples, max_err = np.inf, -np.inf, 0, 0.0
        wall = MonotonicClock()
        w0 = wall.now()
        for k in range(steps):
            s = arm.read_state()
            q_ref = scripted_reference(q0, s.t, duration, phase)
            err = q_ref - s.joints.q
            max_err = max(max_err, float(np.max(np.abs(err))))
            arm.command_torque(arm.bias_torque() + K * err - D * s.joints.dq)
            if robot.ft is not None:
                w = robot.ft.read_latest(max_age=dt)
                ft_samples += 1
                f_min, f_max = np.minimum(f_min, w.force), np.maximum(f_max, w.force)
                nf = float(np.linalg.norm(w.force))
                norm_lo, norm_hi = min(norm_lo, nf), max(norm_hi, nf)
            if writer is not None and robot.camera.frame_due():
                writer.append_data(np.asarray(robot.camera.read().rgb))
                frames += 1
            if realtime:
                sleep_until(w0 + (k + 1) * dt, wall)
        wall_s = wall.now() - w0
        sim_t = arm.read_state().t
    if writer is not None:
        writer.close()
    have_ft = ft_samples > 0
    return DemoSummary(
        duration_s=duration, sim_time_s=sim_t, wall_time_s=wall_s,
        real_time_factor=sim_t / wall_s if wall_s > 0 else math.inf, control_steps=steps,
        ft_samples=ft_samples,
        ft_force_min=tuple(map(float, f_min)) if have_ft else None,
        ft_force_max=tuple(map(float, f_max)) if have_ft else None,
        ft_force_norm_range=(norm_lo, norm_hi) if have_ft else None,
        max_tracking_error_rad=max_err, video_path=str(video) if video is not None else None, video_frames=frames)


def _open_video(path: Path, camera: MujocoCamera):
    import imageio.v2 as imageio

    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise ConfigurationError(f"--video must name an .mp4 file, got {str(path)!r}")
    if not path.parent.exists():
        raise ConfigurationError(f"directory {str(path.parent)!r} for --video does not exist")
    return imageio.get_writer(str(path), fps=camera.config.fps, codec="libx264", quality=7,
                              macro_block_size=8, ffmpeg_log_level="error")
