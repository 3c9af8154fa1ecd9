"""``lag-hw bench policy``: inference latency of the default-size policies (randomly initialised weights).

Figures (ms, p50/p99 over ``args.iters`` timed runs after warm-up):
- force_step_ms: one force-only query: F/T encoder + 10-step DDIM of the force UNet.
- vision_encode_ms: point cloud (N, 6) -> c_V (point encoder + transformer readout).
- lag_step_ms: one composed LAG query: F/T encoder + both UNets at each of 10 DDIM steps.
Each is measured for the eager modules and for the frozen TorchScript UNets (the
composer's ``optimize=True``, which planners use); ``max_abs_diff`` compares the two.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
import torch

from lag_hw.errors import ConfigurationError
from lag_hw.geometry import make_transform, so3_exp
from policies.composer import LagComposer
from policies.diffusion import NoiseSchedule
from policies.nets.force import ForcePolicy
from policies.nets.vision import VisionPolicy
from policies.normalization import ActionNormalization, ForceNormalization


def _timed(fn: Callable[[], object], iters: int, warmup: int = 3) -> dict[str, float]:
    for _ in range(warmup):
        fn()
    ms = []
    for _ in range(iters):
        t0 = time.perf_counter()
        fn()
        ms.append((time.perf_counter() - t0) * 1e3)
    return {"p50": round(float(np.percentile(ms, 50)), 3), "p99": round(float(np.percentile(ms, 99)), 3)}


def bench_policy(args: argparse.Namespace) -> dict:
    threads = int(getattr(args, "threads", 2))
    iters = int(getattr(args, "iters", 30))
    device = str(getattr(args, "device", "cpu"))
    if device != "cpu":
        # The composer and its traces are CPU-only for now; say so rather than time something else.
        raise ConfigurationError(f"bench policy: device {device!r} is not supported yet; valid choices: cpu")
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    vision, force = VisionPolicy(), ForcePolicy()
    rng = np.random.default_rng(0)
    cloud = rng.uniform(-0.3, 0.3, (vision.config.num_points, 6)).astype(np.float32)
    ft = rng.normal(0.0, 5.0, (force.config.ft_steps, 6))
    T1 = make_transform(np.eye(3), [0.5, 0.0, 0.3])
    T2 = make_transform(so3_exp([0.0, 0.0, 0.05]), [0.51, 0.005, 0.29])
    t1, t2 = 0.0, 0.2
    out: dict = {"threads": threads, "iters": iters, "device": device, "torch": torch.__version__,
                 "vision": {"horizon": vision.config.horizon, "unet": list(vision.config.unet.down_dims),
                            "points": vision.config.num_points},
                 "force": {"horizon": force.config.horizon, "unet": list(force.config.unet.down_dims)},
                 "ddim_steps": NoiseSchedule().num_inference_steps}
    results = {}
    for name, optimize in (("eager", False), ("optimized", True)):
        c = LagComposer(vision, force, NoiseSchedule(), ActionNormalization(position_scale=10.0),
                        ForceNormalization(), optimize=optimize)
        cache = c.encode_vision(cloud, T1, t1)
        out[name] = {
            "force_step_ms": _timed(lambda: c.force_only(ft, T2, t2, torch.Generator().manual_seed(1)), iters),
            "vision_encode_ms": _timed(lambda: c.encode_vision(cloud, T1, t1), iters),
            "lag_step_ms": _timed(lambda: c.query(cache, ft, T2, t2, torch.Generator().manual_seed(1)), iters),
        }
        results[name] = c.query(cache, ft, T2, t2, torch.Generator().manual_seed(1)).T_base_tcp
    out["optimized_vs_eager_max_abs_diff"] = float(np.max(np.abs(results["optimized"] - results["eager"])))
    out["lag_rate_hz_p50"] = round(1e3 / out["optimized"]["lag_step_ms"]["p50"], 1)
    return out
