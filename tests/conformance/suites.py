"""Conformance suites shared by every driver, the way python-can runs one suite on every bus.

Usage (in ``tests/<driver>/test_conformance_<driver>.py``)::

    class TestMyFT(ForceTorqueConformance):
        def make_device(self): return lag_hw.make_device("ft", "my_driver", ...)
        def produce(self, device): ...           # make at least one new sample available
        def silence(self, device): ...           # context manager: the source produces nothing

Hooks (override in the subclass):
- ``make_device() -> Device``: a new *unconnected* device.
- ``produce(device)``: cause at least one new sample (a simulation steps; a threaded driver waits briefly).
- ``silence(device)``: a context manager during which the device produces no new samples.
- ``teardown_device(device)``: optional extra clean-up (e.g. stop an emulator).
"""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

import lag_hw
from lag_hw import (
    ArmState,
    DeviceNotConnectedError,
    DeviceTimeoutError,
    InvalidCommandError,
    LagHwError,
    RGBDFrame,
    StaleDataError,
    WrenchSample,
)


class _DeviceConformance:
    """Lifecycle tests common to all device kinds."""

    kind: str = ""

    # --- hooks -------------------------------------------------------------
    def make_device(self):  # pragma: no cover - abstract hook
        raise NotImplementedError

    def teardown_device(self, device) -> None:
        """Extra clean-up after each test; the device itself is closed already."""

    # --- fixtures ----------------------------------------------------------
    @pytest.fixture
    def device(self):
        dev = self.make_device()
        try:
            yield dev
        finally:
            dev.close()
            self.teardown_device(dev)

    @pytest.fixture
    def connected(self, device):
        device.connect()
        return device

    # --- tests -------------------------------------------------------------
    def test_kind_and_unconnected_on_creation(self, device):
        assert device.kind == self.kind
        assert not device.is_connected

    def test_connect_and_close_are_idempotent(self, device):
        device.connect()
        device.connect()
        assert device.is_connected
        device.close()
        device.close()
        assert not device.is_connected

    def test_context_manager_connects_and_closes(self, device):
        with device as d:
            assert d is device and d.is_connected
        assert not device.is_connected

    def test_reconnect_after_close(self, device):
        device.connect()
        device.close()
        device.connect()
        assert device.is_connected

    def test_not_connected_error_is_a_connection_error(self):
        assert issubclass(DeviceNotConnectedError, ConnectionError)
        assert issubclass(DeviceNotConnectedError, LagHwError)


class _SampledConformance(_DeviceConformance):
    sample_type: type = object

    def produce(self, device) -> None:  # pragma: no cover - abstract hook
        raise NotImplementedError

    def silence(self, device):
        return contextlib.nullcontext()

    def _check_sample(self, device, sample) -> None:
        raise NotImplementedError

    def test_read_before_connect_raises_not_connected(self, device):
        with pytest.raises(DeviceNotConnectedError):
            device.read(timeout=0.01)
        with pytest.raises(DeviceNotConnectedError):
            device.read_latest(max_age=1.0)

    def test_read_after_close_raises_not_connected(self, connected):
        self.produce(connected)
        connected.read()
        connected.close()
        with pytest.raises(DeviceNotConnectedError):
            connected.read(timeout=0.01)

    def test_read_returns_a_valid_typed_sample(self, connected):
        self.produce(connected)
        s = connected.read()
        assert isinstance(s, self.sample_type)
        self._check_sample(connected, s)

    def test_consecutive_reads_return_fresh_samples(self, connected):
        self.produce(connected)
        s1 = connected.read()
        self.produce(connected)
        s2 = connected.read()
        assert s2.t > s1.t

    def test_read_latest_accepts_a_fresh_sample(self, connected):
        self.produce(connected)
        s = connected.read_latest(max_age=1.0)
        self._check_sample(connected, s)

    def test_read_latest_refuses_a_sample_older_than_max_age(self, connected):
        self.produce(connected)
        with self.silence(connected):
            with pytest.raises(StaleDataError) as info:
                connected.read_latest(max_age=-1e-9)
        assert info.value.age >= 0.0 and info.value.max_age < 0

    def test_read_times_out_when_nothing_fresh_arrives(self, connected):
        self.produce(connected)
        with self.silence(connected):
            connected.read(timeout=1.0)  # consume whatever arrived before the silence
            with pytest.raises(DeviceTimeoutError):
                connected.read(timeout=0.05)
        assert issubclass(DeviceTimeoutError, TimeoutError)


class ForceTorqueConformance(_SampledConformance):
    """Every F/T driver: samples are WrenchSample with (3,) force in N and (3,) torque in N m."""

    kind = "ft"
    sample_type = WrenchSample

    def _check_sample(self, device, s) -> None:
        assert s.force.shape == (3,) and s.torque.shape == (3,)
        assert s.force.dtype == np.float64 and s.torque.dtype == np.float64
        assert np.all(np.isfinite(s.wrench))
        assert s.valid and s.status == 0
        assert s.frame == device.frame


class CameraConformance(_SampledConformance):
    """Every camera driver: RGBDFrame with uint8 rgb (H, W, 3), float32 depth (H, W) in m, consistent intrinsics."""

    kind = "camera"
    sample_type = RGBDFrame

    def _check_sample(self, device, f) -> None:
        h, w = f.intrinsics.height, f.intrinsics.width
        assert f.rgb.shape == (h, w, 3) and f.rgb.dtype == np.uint8
        assert f.depth.shape == (h, w) and f.depth.dtype == np.float32
        assert np.all(np.isfinite(f.depth)) and np.all(f.depth >= 0)
        assert 0 <= f.intrinsics.cx <= w and 0 <= f.intrinsics.cy <= h
        R = f.T_base_camera[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-6)


class ArmConformance(_DeviceConformance):
    """Every arm driver: typed state, validated torque commands, closed-device errors."""

    kind = "arm"

    def test_description_is_consistent(self, device):
        d = device.description
        n = d.dof
        assert n == len(d.joint_names) > 0
        for arr in (d.torque_limits, d.q_min, d.q_max, d.dq_max):
            assert arr.shape == (n,)
        assert np.all(d.q_min < d.q_max) and np.all(d.torque_limits > 0) and np.all(d.dq_max > 0)
        assert d.model_path.exists()
        assert d.tcp_frame

    def test_state_is_typed_and_finite(self, connected):
        s = connected.read_state()
        assert isinstance(s, ArmState)
        n = connected.dof
        assert s.joints.q.shape == (n,) and s.joints.dq.shape == (n,) and s.joints.tau.shape == (n,)
        assert np.all(np.isfinite(s.joints.q))
        assert s.tcp.position.shape == (3,)

    def test_read_state_when_closed_raises(self, device):
        with pytest.raises(DeviceNotConnectedError):
            device.read_state()
        with pytest.raises(DeviceNotConnectedError):
            device.command_torque(np.zeros(device.dof))

    def test_valid_torque_is_applied_and_reported(self, connected):
        tau = np.zeros(connected.dof)
        applied = connected.command_torque(tau)
        np.testing.assert_array_equal(applied, tau)

    def test_out_of_limit_torque_is_clipped_and_the_clipped_value_returned(self, connected):
        lim = connected.description.torque_limits
        applied = connected.command_torque(10 * lim)
        np.testing.assert_array_equal(applied, lim)

    @pytest.mark.parametrize("bad", ["nan", "inf", "short", "long", "matrix"])
    def test_bad_torque_is_rejected_and_nothing_applied(self, connected, bad):
        n = connected.dof
        connected.command_torque(np.full(n, 0.5))
        before = connected.read_state().joints.tau.copy()
        cmd = {
            "nan": np.r_[np.full(n - 1, 1.0), np.nan],
            "inf": np.r_[np.inf, np.zeros(n - 1)],
            "short": np.zeros(n - 1),
            "long": np.zeros(n + 1),
            "matrix": np.zeros((n, 1)),
        }[bad]
        with pytest.raises(InvalidCommandError):
            connected.command_torque(cmd)
        np.testing.assert_array_equal(connected.read_state().joints.tau, before)

    def test_gripper_command_matches_description(self, connected):
        if connected.description.has_gripper:
            assert np.isfinite(connected.command_gripper(0.02))
            with pytest.raises(InvalidCommandError):
                connected.command_gripper(float("nan"))
        else:
            with pytest.raises(InvalidCommandError):
                connected.command_gripper(0.02)


__all__ = ["ArmConformance", "CameraConformance", "ForceTorqueConformance", "lag_hw"]
