import argparse

import pytest

from lag_hw.errors import ConfigurationError
from policies.bench import bench_policy


def test_bench_reports_every_figure_and_optimized_matches_eager():
    """Smoke test of the command (figures are printed, never judged here)."""
    out = bench_policy(argparse.Namespace(threads=1, iters=1, device="cpu"))
    for variant in ("eager", "optimized"):
        assert set(out[variant]) == {"force_step_ms", "vision_encode_ms", "lag_step_ms"}
        assert all(set(v) == {"p50", "p99"} for v in out[variant].values())
    assert out["optimized_vs_eager_max_abs_diff"] < 1e-5
    with pytest.raises(ConfigurationError, match="valid choices: cpu"):
        bench_policy(argparse.Namespace(threads=1, iters=1, device="tpu"))
