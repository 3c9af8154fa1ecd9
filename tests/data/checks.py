"""Assertions shared by the dataset tests: an episode read back equals the synthetic one it came from."""

from __future__ import annotations

import numpy as np

from policies.data import Episode
from tests.data import synthetic


def assert_episode_matches(ep: Episode, e: int) -> None:
    """Every stream of ``ep`` holds exactly the samples synthetic episode ``e`` produced, at native rates."""
    n = synthetic.n_ticks(e)
    counts = synthetic.expected_counts(e)
    assert (len(ep.arm), len(ep.ft), len(ep.target), len(ep.rgbd["wrist"])) == (
        counts["arm"], counts["ft"], counts["target"], counts["rgbd/wrist"])
    states = [synthetic.arm_state(e, k) for k in range(n)]
    np.testing.assert_array_equal(ep.arm.t, [s.t for s in states])
    np.testing.assert_array_equal(ep.arm.q, [s.joints.q for s in states])
    np.testing.assert_array_equal(ep.arm.dq, [s.joints.dq for s in states])
    np.testing.assert_array_equal(ep.arm.tau, [s.joints.tau for s in states])
    np.testing.assert_array_equal(ep.arm.T_base_tcp, [s.tcp.matrix() for s in states])
    np.testing.assert_array_equal(ep.arm.gripper, [np.nan if s.gripper is None else s.gripper for s in states])
    wrenches = [synthetic.wrench(e, k) for k in range(n)]
    np.testing.assert_array_equal(ep.ft.t, [w.t for w in wrenches])
    np.testing.assert_array_equal(ep.ft.wrench, [w.wrench for w in wrenches])
    np.testing.assert_array_equal(ep.ft.valid, [w.valid for w in wrenches])
    np.testing.assert_array_equal(ep.ft.status, [w.status for w in wrenches])
    targets = [synthetic.target(e, i) for i in range(counts["target"])]
    np.testing.assert_array_equal(ep.target.t, [t for t, _, _ in targets])
    np.testing.assert_array_equal(ep.target.T_base_tcp, [T for _, T, _ in targets])
    np.testing.assert_array_equal(ep.target.gripper, [g for _, _, g in targets])
    cam = ep.rgbd["wrist"]
    for i in (0, len(cam) // 2, len(cam) - 1):
        want, got = synthetic.frame(e, i), cam.frame(i)
        assert (got.t, got.frame_index, got.camera, got.intrinsics) == (want.t, want.frame_index, "wrist", want.intrinsics)
        np.testing.assert_array_equal(got.rgb, want.rgb)
        np.testing.assert_array_equal(got.depth, want.depth)
        np.testing.assert_array_equal(got.T_base_camera, want.T_base_camera)
    np.testing.assert_array_equal(cam.t, [synthetic.frame(e, i).t for i in range(len(cam))])
    assert ep.meta.task == "synthetic" and ep.meta.seed == e and ep.meta.placement == {"peg_xy": [0.1 * e, -0.2]}
    assert ep.meta.success == (e % 2 == 0) and ep.meta.metrics == {"final_error_m": 1e-3 * e}
