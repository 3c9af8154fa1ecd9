"""``lag-hw bench record`` (or ``python -m policies.data.bench``): cost of recording a demonstration.

Records ``--seconds`` (default 10) of data at the paper's rates into a temporary dataset: arm state and
F/T at 1 kHz (7 DoF), targets at 50 Hz, one 320x240 RGB-D camera at 20 Hz (smooth synthetic images).
Only the recorder's own calls are timed (building the samples is the producer's cost). Figures:

- append_us: p50 / p99 / max of one tick's recorder calls (arm + F/T, plus target/frame when due);
  the max includes the flushes, i.e. the longest stall a loop that records inline would see
- ticks_over_1ms: ticks whose recorder calls took more than a whole 1 kHz period
- flush_ms: p50 / max of the ticks that flushed a stream (about every ``flush_every_s``)
- realtime_factor: recorded seconds per second spent in the recorder
- commit_ms (durable, fsync'ed), read_lowdim_ms (open + load arm/F/T/targets), read_frame_ms, store_mb
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from lag_hw.geometry import make_transform, so3_exp
from lag_hw.types import ArmState, CameraIntrinsics, JointState, Pose, RGBDFrame, WrenchSample
from policies.data.reader import Dataset
from policies.data.schema import CameraSchema, DatasetSchema, EpisodeMeta
from policies.data.writer import DatasetWriter

_W, _H, _DOF = 320, 240, 7


def _pct(x: list[float], q: float) -> float | None:
    return round(float(np.percentile(x, q)), 3) if x else None


def bench_record(args: argparse.Namespace) -> dict:
    seconds = float(getattr(args, "seconds", None) or 10.0)
    n = int(seconds * 1000)
    schema = DatasetSchema(dof=_DOF, cameras=(CameraSchema(name="wrist", width=_W, height=_H),))
    K = CameraIntrinsics(fx=300.0, fy=300.0, cx=_W / 2, cy=_H / 2, width=_W, height=_H)
    yy, xx = np.mgrid[0:_H, 0:_W]
    T_cam = make_transform(np.eye(3), [0.5, 0.0, 1.0])
    tick_us, flush_ms = [], []
    with tempfile.TemporaryDirectory(prefix="lag-hw-bench-record-") as tmp:
        path = Path(tmp) / "bench.zarr"
        with DatasetWriter(path, schema, durable=True) as writer:
            with writer.episode(EpisodeMeta(task="bench")) as ep:
                for k in range(n):
                    t = k * 1e-3
                    q = np.sin(t + np.arange(_DOF))
                    state = ArmState(t, JointState(q, np.cos(q), 0.1 * q), Pose([0.4, 0.0, 0.3 + 0.01 * np.sin(t)],
                                     so3_exp([0.0, 0.0, t])), gripper=0.04)
                    wrench = WrenchSample(t + 2e-4, force=[0.0, 0.0, -5.0 + np.sin(t)], torque=[0.0, 0.01, 0.0],
                                          frame="ft_sensor")
                    frame = None
                    if k % 50 == 0:
                        phase = k // 50
                        rgb = np.stack([(xx + phase) % 256, (yy + 2 * phase) % 256, np.full_like(xx, phase % 256)],
                                       axis=-1).astype(np.uint8)
                        depth = (1.0 + 1e-3 * xx + 1e-4 * phase).astype(np.float32)
                        frame = RGBDFrame(t + 3e-4, rgb, depth, K, T_cam, camera="wrist", frame_index=phase)
                    before = sum(ep.written.values())
                    t0 = time.perf_counter()
                    ep.append_arm(state)
                    ep.append_ft(wrench)
                    if k % 20 == 0:
                        ep.append_target(t + 5e-4, state.tcp, 0.04)
                    if frame is not None:
                        ep.append_rgbd(frame)
                    dt = time.perf_counter() - t0
                    tick_us.append(dt * 1e6)
                    if sum(ep.written.values()) != before:
                        flush_ms.append(dt * 1e3)
                t_commit = time.perf_counter()
            commit_ms = (time.perf_counter() - t_commit) * 1e3
        store_mb = sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) / 1e6
        t0 = time.perf_counter()
        episode = Dataset(path).episode(0)
        read_ms = (time.perf_counter() - t0) * 1e3
        cam = episode.rgbd["wrist"]
        t0 = time.perf_counter()
        for i in range(len(cam)):
            cam.frame(i)
        frame_ms = (time.perf_counter() - t0) * 1e3 / max(1, len(cam))
    return {
        "recorded_s": seconds,
        "samples": {"arm": len(episode.arm), "ft": len(episode.ft), "target": len(episode.target), "rgbd": len(cam)},
        "append_us": {"p50": _pct(tick_us, 50), "p99": _pct(tick_us, 99), "max": _pct(tick_us, 100)},
        "ticks_over_1ms": int(sum(u > 1000.0 for u in tick_us)),
        "flush_ms": {"count": len(flush_ms), "p50": _pct(flush_ms, 50), "max": _pct(flush_ms, 100)},
        "realtime_factor": round(seconds / (sum(tick_us) * 1e-6), 1),
        "commit_ms": round(commit_ms, 1),
        "read_lowdim_ms": round(read_ms, 1),
        "read_frame_ms": round(frame_ms, 3),
        "store_mb": round(store_mb, 2),
    }


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=None, help="seconds of data to record (default 10)")
    print(json.dumps(bench_record(ap.parse_args()), indent=2))
