"""Smoke test of ``lag-hw bench record``: it runs and reports what it recorded (counts, never speed)."""

from __future__ import annotations

import argparse

from policies.data.bench import bench_record


def test_bench_record_reports_its_figures() -> None:
    figures = bench_record(argparse.Namespace(seconds=1.1))
    assert figures["samples"] == {"arm": 1100, "ft": 1100, "target": 55, "rgbd": 22}
    assert figures["flush_ms"]["count"] >= 1 and figures["store_mb"] > 0
    assert set(figures["append_us"]) == {"p50", "p99", "max"}
