"""A minimal lockstep MuJoCo arm + F/T reader over a raw ``MjModel``, for controller tests and the bench.

This is deliberately small and independent of ``drivers.mujoco`` (the full backend
with its shared-simulation registry, cameras and scenes): the controller's
deterministic tests and ``lag-hw bench control`` need only "apply torque, advance one
control period, read state and the F/T site's wrench". Each ``command_torque`` advances
physics by one control period (``step_on_command`` lockstep, like ``MujocoArm``).

The model may be any MJCF that contains the arm (e.g. the arm plus a wall built with
:func:`arm_with_wall`); joints are looked up by name, the F/T wrench is read from the
``force``/``torque`` sensors on the F/T site (wrench the tool applies to the sensor,
site frame, the sign convention of ``drivers.mujoco.ft``).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path  # noqa: E402
from typing import ClassVar  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import ArrayLike, NDArray  # noqa: E402

from lag_hw.errors import ConfigurationError  # noqa: E402
from lag_hw.geometry import make_transform  # noqa: E402
from lag_hw.interfaces import Arm, ArmDescription, DriverConfig, ForceTorqueSensor  # noqa: E402
from lag_hw.types import ArmState, JointState, Pose, WrenchSample  # noqa: E402

#: the shipped arm model (the same file the Pinocchio model is built from)
PANDA_XML = Path(__file__).resolve().parents[1] / "drivers" / "mujoco" / "assets" / "panda.xml"
JOINTS = tuple(f"joint{i}" for i in range(1, 8))
HOME_Q = (0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398)


def arm_with_wall(arm_xml: Path = PANDA_XML, x: float = 0.6, z: tuple[float, float] = (0.0, 1.0),
                  stiffness: float | None = None) -> mujoco.MjModel:
    """The arm plus a rigid, frictionless vertical wall: face on the plane ``x`` (m, base frame),
    spanning heights ``z`` (m) (keep it below the arm's links to touch only the tool).

    ``stiffness``: None = MuJoCo's default (near-rigid) contact; else a soft contact of
    this normal stiffness (N/m, via solref = (-stiffness, -damping)).
    """
    spec = mujoco.MjSpec.from_file(str(arm_xml))
    zc, hz = 0.5 * (z[0] + z[1]), 0.5 * (z[1] - z[0])
    body = spec.worldbody.add_body(name="wall", pos=[x + 0.05, 0.0, zc])
    g = body.add_geom(name="wall_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05, 0.6, hz],
                      contype=1, conaffinity=3, friction=[0.0, 0.0, 0.0], condim=1)
    if stiffness is not None:
        g.solref = [-stiffness, -2.0 * np.sqrt(stiffness)]
    return spec.compile()


class SimArmConfig(DriverConfig):
    """Options of :class:`SimArm` (the model itself is passed to the constructor)."""

    control_dt: float = 0.001


class SimArm(Arm):
    """Torque-controlled arm over a raw MjModel, advanced one control period per command."""

    config_model: ClassVar[type[SimArmConfig]] = SimArmConfig

    def __init__(self, model: mujoco.MjModel | None = None, config: SimArmConfig | None = None,
                 arm_xml: Path = PANDA_XML, initial_q: ArrayLike = HOME_Q, tcp_site: str = "tcp",
                 ft_site: str = "ft_sensor") -> None:
        super().__init__(config)
        self.m = model if model is not None else mujoco.MjModel.from_xml_path(str(arm_xml))
        self.d = mujoco.MjData(self.m)
        self.arm_xml, self.tcp_site_name, self.ft_site_name = Path(arm_xml), tcp_site, ft_site
        m = self.m

        def need(obj, name: str) -> int:
            i = mujoco.mj_name2id(m, obj, name)
            if i < 0:
                raise ConfigurationError(f"{name!r} not found in the model")
            return i

        jids = [need(mujoco.mjtObj.mjOBJ_JOINT, j) for j in JOINTS]
        self.qadr = np.array([m.jnt_qposadr[j] for j in jids])
        self.vadr = np.array([m.jnt_dofadr[j] for j in jids])
        self.tcp_site = need(mujoco.mjtObj.mjOBJ_SITE, tcp_site)
        self.f_adr = m.sensor_adr[need(mujoco.mjtObj.mjOBJ_SENSOR, "ft_force")]
        self.t_adr = m.sensor_adr[need(mujoco.mjtObj.mjOBJ_SENSOR, "ft_torque")]
        self.substeps = max(1, int(round(self.config.control_dt / m.opt.timestep)))
        nid = need(mujoco.mjtObj.mjOBJ_NUMERIC, "dq_max")
        dq_max = m.numeric_data[m.numeric_adr[nid]:m.numeric_adr[nid] + len(jids)].copy()
        rng = m.jnt_range[jids]
        self._description = ArmDescription(
            model_path=self.arm_xml, model_format="mjcf", joint_names=JOINTS, tcp_frame=tcp_site,
            ft_frame=ft_site, torque_limits=np.array([87.0] * 4 + [12.0] * 3), q_min=rng[:, 0].copy(),
            q_max=rng[:, 1].copy(), dq_max=dq_max)
        self.set_joint_positions(initial_q)

    @property
    def description(self) -> ArmDescription:
        return self._description

    @property
    def time(self) -> float:
        return float(self.d.time)

    def _connect(self) -> None:
        pass

    def _close(self) -> None:
        pass

    def set_joint_positions(self, q: ArrayLike, dq: ArrayLike | None = None, hold: bool = True) -> None:
        """Teleport to q (7,) with velocity dq; ``hold`` sets the torque to gravity compensation."""
        self.d.qpos[self.qadr] = np.asarray(q, dtype=np.float64)
        self.d.qvel[self.vadr] = 0.0 if dq is None else np.asarray(dq, dtype=np.float64)
        mujoco.mj_forward(self.m, self.d)
        self.d.ctrl[:] = self.d.qfrc_bias[self.vadr] if hold else 0.0

    def _read_state(self) -> ArmState:
        d = self.d
        T = make_transform(d.site_xmat[self.tcp_site].reshape(3, 3), d.site_xpos[self.tcp_site])
        return ArmState(t=float(d.time), joints=JointState(d.qpos[self.qadr], d.qvel[self.vadr], d.ctrl[:7]),
                        tcp=Pose.from_matrix(T))

    def _apply_torque(self, tau: NDArray[np.float64]) -> None:
        self.d.ctrl[:7] = tau
        for _ in range(self.substeps):
            mujoco.mj_step(self.m, self.d)
        mujoco.mj_forward(self.m, self.d)

    def step(self, n: int = 1) -> None:
        """Advance physics ``n`` control periods holding the current torque (time passing without commands)."""
        for _ in range(n * self.substeps):
            mujoco.mj_step(self.m, self.d)
        mujoco.mj_forward(self.m, self.d)

    def wrench(self) -> WrenchSample:
        """F/T reading now: the wrench the tool applies to the sensor, site frame (as
        ``drivers.mujoco.ft``; MuJoCo's sensors report the opposite, hence the sign)."""
        s = self.d.sensordata
        return WrenchSample(t=float(self.d.time), force=-s[self.f_adr:self.f_adr + 3],
                            torque=-s[self.t_adr:self.t_adr + 3], frame=self.ft_site_name)


class SimForceTorque(ForceTorqueSensor):
    """F/T sensor reading :meth:`SimArm.wrench` on demand; ``frozen`` stops new samples (fault injection)."""

    def __init__(self, arm: SimArm) -> None:
        super().__init__(None, clock=_SimTime(arm))
        self.arm = arm
        self.frozen = False

    def _connect(self) -> None:
        pass

    def _close(self) -> None:
        pass

    def _before_read(self) -> None:
        if not self.frozen:
            self._publish(self.arm.wrench())


class _SimTime:
    def __init__(self, arm: SimArm) -> None:
        self.arm = arm

    def now(self) -> float:
        return self.arm.time
