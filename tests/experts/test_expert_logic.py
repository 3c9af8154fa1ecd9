"""The experts' force-driven switches and their behaviour without F/T data, on fake devices (no simulation)."""

from __future__ import annotations

import numpy as np
import pytest

from lag_hw.clock import VirtualClock
from lag_hw.errors import ConfigurationError
from policies.experts.flip import FlipExpert, FlipExpertConfig, FlipScene
from policies.experts.polish import PolishExpert, PolishExpertConfig, PolishScene
from policies.experts.registry import expert_config_for, list_experts
from tests.experts.fakes import R_DOWN, SetForce, StillArm

SCENE = FlipScene(box_xy=(0.45, 0.0), box_yaw=0.0, box_half=(0.025, 0.035, 0.035), target_face_x=0.60,
                  target_height=0.02, tool_radius=0.015)


def _rig():
    clock = VirtualClock()
    arm, ft = StillArm(clock), SetForce(clock)
    arm.connect(), ft.connect()
    pushed: list[tuple[float, np.ndarray]] = []

    def push(t, T, now):
        assert t > now
        pushed.append((t, np.array(T)))
        return True

    return clock, arm, ft, push, pushed


def _run(expert, clock, ticks, arm=None, follow=True):
    """Step ``ticks`` expert periods; the fake TCP follows the commanded target when ``follow``."""
    for _ in range(ticks):
        expert.step(clock)
        if follow and arm is not None and expert.p_cmd is not None:
            arm.position = expert.p_cmd.copy()
        clock.advance_to(clock.now() + expert.period)


def test_flip_low_push_ends_on_the_force_rise_not_on_position():
    clock, arm, ft, push, pushed = _rig()
    e = FlipExpert(arm, ft, push, FlipExpertConfig(), np.random.default_rng(0), SCENE)
    for _ in range(2000):
        if e.stage == "push_low":
            break
        _run(e, clock, 1, arm)
    assert e.stage == "push_low"
    _run(e, clock, 25, arm)                         # free push: no force, it keeps going
    assert e.stage == "push_low" and e.x_stall is None
    ft.force = np.array([-5.0, 0.0, 0.0])           # the step stops the box: 5 N against the push (+x)
    _run(e, clock, 2, arm)
    assert e.stage == "push_low"                    # a 2-tick spike is not a stall
    _run(e, clock, 2, arm)
    assert e.stage == "back_off" and e.x_stall is not None
    # every target kept the tool orientation and stamps increase
    ts = [t for t, _ in pushed]
    assert all(b > a for a, b in zip(ts, ts[1:]))
    assert all(np.allclose(T[:3, :3], R_DOWN) for _, T in pushed)


def test_flip_expert_pushes_nothing_without_fresh_ft():
    clock, arm, ft, push, pushed = _rig()
    e = FlipExpert(arm, ft, push, FlipExpertConfig(), np.random.default_rng(0), SCENE)
    _run(e, clock, 30, arm)
    n, t_motion = len(pushed), e.t
    ft.silent = True                                # F/T frames stop
    _run(e, clock, 20, arm)
    assert len(pushed) == n and e.t == t_motion and e.stats.ft_unavailable == 20
    ft.silent = False
    _run(e, clock, 5, arm)
    assert len(pushed) == n + 5


def test_polish_touch_down_is_detected_by_force_and_depth_follows_force_error():
    clock, arm, ft, push, pushed = _rig()
    phi = np.linspace(-0.6, 0.6, 40)
    normals = np.stack([np.sin(phi), np.zeros_like(phi), np.cos(phi)], axis=1)
    scene = PolishScene(points=np.array([0.45, 0.0, -0.1]) + 0.15 * normals, normals=normals, tool_radius=0.015)
    e = PolishExpert(arm, ft, push, PolishExpertConfig(force_target_n=(6.0, 6.0)), np.random.default_rng(1), scene)
    for _ in range(3000):
        if e.stage == "descend":
            break
        _run(e, clock, 1, arm)
    assert e.stage == "descend"
    _run(e, clock, 20, arm)
    assert e.stage == "descend"                     # no force: keeps descending
    n0 = normals[0]
    # the surface pushes back along its normal; in the TCP frame (tool down) that is R_DOWN^T f_base
    ft.force = R_DOWN.T @ (2.0 * n0)
    _run(e, clock, 3, arm)
    assert e.stage == "press"
    d0 = e.depth
    _run(e, clock, 10, arm)
    assert e.depth > d0                             # 2 N < 6 N target: press deeper
    ft.force = R_DOWN.T @ (12.0 * n0)
    d1 = e.depth
    _run(e, clock, 10, arm)
    assert e.depth < d1                             # too hard: back off


def test_expert_registry_names_and_errors():
    assert list_experts() == ["flip", "polish_curve"]
    assert isinstance(expert_config_for("flip"), FlipExpertConfig)
    with pytest.raises(ConfigurationError, match="valid choices: flip, polish_curve"):
        expert_config_for("stack_cups")
    with pytest.raises(ConfigurationError, match="invalid flip expert options"):
        expert_config_for("flip", {"stall_force_n": -1.0})
