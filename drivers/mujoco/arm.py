"""MujocoArm: the simulated torque-controlled arm.

Torques go to the joints' motor actuators (``data.ctrl``, divided by the gear).
With ``step_on_command`` (default) every accepted ``command_torque`` also advances
the simulation by one control period, so a controller loop and the physics run
in lockstep; otherwise advance with :meth:`MujocoArm.step`.

Besides the :class:`~lag_hw.interfaces.Arm` interface it offers sim-only helpers
for scripted demos and tests: :meth:`bias_torque` (gravity + Coriolis, for
gravity compensation), :meth:`mass_matrix`, :meth:`set_joint_positions`,
:meth:`step`, :meth:`body_pose` and the shared :attr:`sim`.
"""

from __future__ import annotations

import drivers.mujoco  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

from functools import cached_property
from pathlib import Path
from typing import ClassVar

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from drivers.mujoco import ARM_XML, SCENE_XML
from drivers.mujoco.config import MujocoArmConfig
from drivers.mujoco.sim import MujocoSimulation, SimClock, acquire, release
from lag_hw.clock import Clock
from lag_hw.errors import ConfigurationError, DeviceNotConnectedError, InvalidCommandError
from lag_hw.geometry import invert
from lag_hw.interfaces import Arm, ArmDescription
from lag_hw.types import ArmState, JointState, Pose


class _ArmIndex:
    """Where the arm's joints live in one MjModel: qpos/dof addresses, actuators, gears, limits."""

    def __init__(self, model: mujoco.MjModel, cfg: MujocoArmConfig, model_name: str) -> None:
        def need(obj: mujoco.mjtObj, name: str, what: str, count: int) -> int:
            i = mujoco.mj_name2id(model, obj, name)
            if i < 0:
                names = [mujoco.mj_id2name(model, obj, j) for j in range(count)]
                raise ConfigurationError.unknown_name(f"{what} in {model_name}", name, [x for x in names if x])
            return i

        jids = [need(mujoco.mjtObj.mjOBJ_JOINT, j, "joint", model.njnt) for j in cfg.joints]
        for name, j in zip(cfg.joints, jids):
            if int(model.jnt_type[j]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                raise ConfigurationError(f"joint {name!r} is not a hinge or slide joint")
        self.qpos = np.array([model.jnt_qposadr[j] for j in jids])
        self.dof = np.array([model.jnt_dofadr[j] for j in jids])
        act = []
        for name, j in zip(cfg.joints, jids):
            hits = [a for a in range(model.nu)
                    if int(model.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT) and model.actuator_trnid[a, 0] == j]
            if len(hits) != 1:
                raise ConfigurationError(f"joint {name!r} needs exactly one motor actuator in {model_name}, "
                                         f"found {len(hits)}")
            act.append(hits[0])
        self.actuators = np.array(act)
        self.gear = model.actuator_gear[self.actuators, 0].copy()
        self.tcp_site = need(mujoco.mjtObj.mjOBJ_SITE, cfg.tcp_site, "site", model.nsite)
        if cfg.ft_site is not None:
            need(mujoco.mjtObj.mjOBJ_SITE, cfg.ft_site, "site", model.nsite)
        self.base_body = need(mujoco.mjtObj.mjOBJ_BODY, cfg.base_body, "body", model.nbody)

        lim = np.full(len(jids), np.inf)
        for i, (j, a) in enumerate(zip(jids, self.actuators)):
            if model.jnt_actfrclimited[j]:
                lim[i] = min(lim[i], np.min(np.abs(model.jnt_actfrcrange[j])))
            if model.actuator_ctrllimited[a]:
                lim[i] = min(lim[i], np.min(np.abs(model.actuator_ctrlrange[a])) * abs(self.gear[i]))
        if not np.all(np.isfinite(lim)):
            bad = [n for n, x in zip(cfg.joints, lim) if not np.isfinite(x)]
            raise ConfigurationError(f"joints {bad} have no torque limit (set actuatorfrcrange or ctrlrange)")
        self.torque_limits = lim
        rng = model.jnt_range[jids]
        limited = model.jnt_limited[jids].astype(bool)
        self.q_min = np.where(limited, rng[:, 0], -np.inf)
        self.q_max = np.where(limited, rng[:, 1], np.inf)
        nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, "dq_max")
        if nid >= 0 and model.numeric_size[nid] == len(jids):
            adr = model.numeric_adr[nid]
            self.dq_max = model.numeric_data[adr:adr + len(jids)].copy()
        else:
            raise ConfigurationError(f"{model_name} has no custom numeric 'dq_max' with {len(jids)} values "
                                     "(joint velocity limits, rad/s)")


class MujocoArm(Arm):
    """Simulated torque-controlled arm (default: the Panda-kinematics arm of the shipped scene).

    ``clock`` is not used: every MuJoCo device reads simulation time.
    """

    config_model: ClassVar[type[MujocoArmConfig]] = MujocoArmConfig
    config: MujocoArmConfig

    def __init__(self, config: MujocoArmConfig | None = None, clock: Clock | None = None) -> None:
        super().__init__(config, None)
        self.clock = SimClock()
        self._sim: MujocoSimulation | None = None
        self._ix: _ArmIndex | None = None

    # --- description (available before connect) --------------------------------
    @cached_property
    def description(self) -> ArmDescription:
        cfg = self.config
        scene = cfg.model if cfg.model is not None else SCENE_XML
        model = self._sim.model if self._sim is not None else mujoco.MjModel.from_xml_path(str(scene))
        ix = _ArmIndex(model, cfg, Path(scene).name)
        if cfg.arm_model is not None:
            arm_model = Path(cfg.arm_model)
        else:
            arm_model = ARM_XML if Path(scene).resolve() == SCENE_XML else Path(scene)
        return ArmDescription(
            model_path=arm_model.resolve(), model_format="mjcf", joint_names=tuple(cfg.joints),
            tcp_frame=cfg.tcp_site, ft_frame=cfg.ft_site, torque_limits=ix.torque_limits,
            q_min=ix.q_min, q_max=ix.q_max, dq_max=ix.dq_max, has_gripper=False, compensates_gravity=False)

    # --- lifecycle ---------------------------------------------------------------
    def _connect(self) -> None:
        sim = acquire(self.config, f"arm ({self.name})")
        try:
            ix = _ArmIndex(sim.model, self.config, sim.settings.model.name)
            if self.config.initial_q is not None:
                q = np.asarray(self.config.initial_q, dtype=np.float64)
                with sim.lock:
                    sim.data.qpos[ix.qpos] = q
                    sim.data.qvel[ix.dof] = 0.0
                    sim.data.ctrl[ix.actuators] = 0.0
                    sim.forward()
            if self.config.hold_on_connect:
                with sim.lock:
                    sim.forward()
                    sim.data.ctrl[ix.actuators] = sim.data.qfrc_bias[ix.dof] / ix.gear
        except BaseException:
            release(sim)
            raise
        self._sim, self._ix = sim, ix
        self.clock.sim = sim

    def _close(self) -> None:
        sim, self._sim, self._ix = self._sim, None, None
        self.clock.sim = None
        if sim is not None:
            release(sim)

    @property
    def sim(self) -> MujocoSimulation:
        """The shared simulation (connected devices only)."""
        if self._sim is None:
            raise DeviceNotConnectedError(f"{self.name} is not connected; call connect() first")
        return self._sim

    # --- Arm hooks ---------------------------------------------------------------
    def _read_state(self) -> ArmState:
        sim, ix = self.sim, self._ix
        d = sim.data
        with sim.lock:
            q = d.qpos[ix.qpos].copy()
            dq = d.qvel[ix.dof].copy()
            tau = d.ctrl[ix.actuators] * ix.gear
            R_world_tcp = d.site_xmat[ix.tcp_site].reshape(3, 3).copy()
            p_world_tcp = d.site_xpos[ix.tcp_site].copy()
            R_world_base = d.xmat[ix.base_body].reshape(3, 3).copy()
            p_world_base = d.xpos[ix.base_body].copy()
            t = sim.time
        # T_base_tcp = T_world_base^-1 T_world_tcp
        R_bw = R_world_base.T
        tcp = Pose(R_bw @ (p_world_tcp - p_world_base), R_bw @ R_world_tcp)
        return ArmState(t=t, joints=JointState(q, dq, tau), tcp=tcp)

    def _apply_torque(self, tau: NDArray[np.float64]) -> None:
        sim, ix = self.sim, self._ix
        with sim.lock:
            sim.data.ctrl[ix.actuators] = tau / ix.gear
            if self.config.step_on_command:
                sim.step(1)

    # --- sim-only helpers ---------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance the shared simulation ``n`` control periods, holding the last torque."""
        self._require_connected()
        self.sim.step(n)

    def bias_torque(self) -> NDArray[np.float64]:
        """Gravity + Coriolis/centrifugal joint torques (n,) in N m at the current state (``qfrc_bias``).

        Commanding exactly this holds the arm still (gravity compensation).
        """
        sim = self.sim
        with sim.lock:
            return sim.data.qfrc_bias[self._ix.dof].copy()

    def mass_matrix(self) -> NDArray[np.float64]:
        """Joint-space inertia matrix (n, n) of the arm's joints at the current state, kg m^2."""
        sim = self.sim
        with sim.lock:
            M = np.zeros((sim.model.nv, sim.model.nv))
            mujoco.mj_fullM(sim.model, sim.data, M)  # MuJoCo 4: (m, d, dst); MjData.qM is gone
        return M[np.ix_(self._ix.dof, self._ix.dof)]

    def set_joint_positions(self, q: ArrayLike, dq: ArrayLike | None = None) -> None:
        """Teleport the joints to q (n,) rad with velocity dq (n,) rad/s (default 0); time does not advance."""
        self._require_connected()
        n = self.dof
        q = np.asarray(q, dtype=np.float64)
        dq = np.zeros(n) if dq is None else np.asarray(dq, dtype=np.float64)
        if q.shape != (n,) or dq.shape != (n,) or not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            raise InvalidCommandError(f"q and dq must be finite arrays of shape ({n},)")
        sim = self.sim
        with sim.lock:
            sim.data.qpos[self._ix.qpos] = q
            sim.data.qvel[self._ix.dof] = dq
            sim.forward()

    def body_pose(self, body: str) -> Pose:
        """Pose ``T_base_body`` of any named body of the scene (e.g. the free ``box``)."""
        sim = self.sim
        with sim.lock:
            return Pose.from_matrix(invert(sim.body_transform(self.config.base_body)) @ sim.body_transform(body))
