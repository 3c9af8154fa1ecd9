"""``lag-hw bench sim``: MuJoCo physics steps/s under torque control and RGB-D frames/s (figures, not tests)."""

from __future__ import annotations

import argparse
import time

from drivers.mujoco.arm import MujocoArm
from drivers.mujoco.camera import MujocoCamera
from drivers.mujoco.config import MujocoArmConfig, MujocoCameraConfig

def _physics(seconds: float) -> dict:
    """Lockstep torque control through the driver: read_state, bias torque + PD, command (1 control period)."""
    arm = MujocoArm(MujocoArmConfig(sim="bench-physics"))
    with arm:
        q0 = arm.read_state().joints.q.copy()
        K, D = 100.0, 10.0
        steps, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            for _ in range(100):
                s = arm.read_state()
                arm.command_torque(arm.bias_torque() + K * (q0 - s.joints.q) - D * s.joints.dq)
            steps += 100
        wall = time.perf_counter() - t0
        sub = arm.sim.settings.substeps
        dt = arm.sim.settings.physics_dt
    # raw mj_step for reference (no driver, no state reads)
    import mujoco

    from drivers.mujoco import SCENE_XML

    m = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    d = mujoco.MjData(m)
    raw, t1 = 0, time.perf_counter()
    while time.perf_counter() - t1 < min(seconds, 1.0):
        for _ in range(1000):
            d.ctrl[:] = d.qfrc_bias[: m.nu]
            mujoco.mj_step(m, d)
        raw += 1000
    raw_wall = time.perf_counter() - t1
    return {
        "control_steps_per_s": steps / wall,
        "physics_steps_per_s": steps * sub / wall,
        "physics_dt_s": dt,
        "real_time_factor": steps * sub * dt / wall,
        "raw_mj_step_per_s": raw / raw_wall,
    }

def _render(seconds: float) -> dict:
    cam_cfg = MujocoCameraConfig(sim="bench-render")
    arm = MujocoArm(MujocoArmConfig(sim="bench-render"))
    cam = MujocoCamera(cam_cfg)
    with arm, cam:
        cam.read()  # first frame compiles shaders
        per = max(1, int(round(cam.period / arm.sim.control_dt)))
        frames, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            arm.step(per)
            cam.read()
            frames += 1
        wall = time.perf_counter() - t0
    return {"rgbd_frames_per_s": frames / wall, "rgbd_resolution": f"{cam_cfg.width}x{cam_cfg.height}",
            "rgbd_ms_per_frame": 1e3 * wall / frames}

def bench_sim(args: argparse.Namespace) -> dict:
    """Figures: physics/control steps per second (no rendering) and RGB-D frames per second (default size)."""
    seconds = args.seconds if getattr(args, "seconds", None) is not None else 3.0
    out = {"seconds_per_figure": seconds}
    out.update(_physics(seconds))
    out.update(_render(seconds))
    out["note"] = "wall-clock figures on a shared machine; noisy"
    return {k: (round(v, 3) if isinstance(v, float) else v) for k, v in out.items()}

if __name__ == "__main__":  # pragma: no cover
    print(bench_sim(argparse.Namespace(seconds=None)))
