"""The Polish Curve expert: touch down on the curved surface, then follow the curve at a regulated normal force.

Plan from one look at the scene (:class:`PolishScene`: points and outward normals along the
curve over the marked strip, and the tool's ball radius). With the tool pointing down, the
TCP that puts the ball ``d`` m into the surface at curve point p (normal n) is

    tcp(p, n, d) = p + (r - d) n + r z_tool        (ball centre p + (r - d) n; tcp = lowest point)

Stages, driven by the measured normal force ``F_n = force . n`` (what the surface pushes the
tool with, along the outward normal):

    approach   above the first curve point
    lower      to ``approach_gap_m`` off the surface along its normal, then zero the sensor
    descend    along -n at ``descend_speed`` until F_n > ``contact_force_n`` (touch detected by force)
    press      regulate the depth until F_n settles at the episode's force target
    follow     move along the curve at constant speed; the depth follows the force error
               (d' = force_gain (F_target - F_n)), so the normal force stays at the target while
               the surface curves away under the tool
    lift       straight up; then hold (done)

Randomized per episode: force target, speed along the curve, how far past the strip it goes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from policies.experts.base import Array, Expert, ExpertConfig, Ramp, uniform

if TYPE_CHECKING:
    from drivers.mujoco.sim import MujocoSimulation
    from drivers.mujoco.tasks.polish import PolishCurveTask

Range = tuple[float, float]


@dataclass(frozen=True)
class PolishScene:
    """What the operator sees before the episode: curve ``points`` (n, 3) m on the surface and their unit
    outward ``normals`` (n, 3), base frame, ordered along the curve; the tool's ball radius (m)."""

    points: NDArray[np.float64]
    normals: NDArray[np.float64]
    tool_radius: float

    @classmethod
    def observe(cls, task: PolishCurveTask, sim: MujocoSimulation, tool_geom: str = "tool_tip",
                n: int = 80, phi_max: float = 0.62) -> "PolishScene":
        """The privileged look, once at the start of an episode."""
        pts, normals = task.curve_path(sim, n=n, phi_max=phi_max)
        return cls(points=pts, normals=normals,
                   tool_radius=float(sim.model.geom_size[sim.id_of("geom", tool_geom)][0]))


class PolishExpertConfig(ExpertConfig):
    """Polish expert options: m, m/s, N; ranges (lo, hi) are drawn uniformly per episode."""

    clearance_m: float = Field(0.07, gt=0, description="height of the approach above the first point")
    move_speed: float = Field(0.2, gt=0, le=0.25)
    approach_gap_m: float = Field(0.01, gt=0)
    descend_speed: float = Field(0.015, gt=0)
    contact_force_n: float = Field(1.0, gt=0)
    force_target_n: Range = (5.0, 7.0)
    follow_speed: Range = (0.02, 0.03)
    #: fraction of the observed curve (phi_max on each side) the episode covers, from each end
    coverage: Range = (0.93, 1.0)
    force_gain: float = Field(0.012, gt=0, description="m of depth per N of force error per s")
    max_depth_m: float = Field(0.04, gt=0)
    press_s: float = Field(0.5, ge=0)
    lift_m: float = Field(0.08, gt=0)
    descend_timeout_s: float = Field(6.0, gt=0)


class PolishExpert(Expert):
    """Scripted Polish Curve demonstrations (see the module docstring)."""

    config: PolishExpertConfig

    def __init__(self, arm, ft, push, config: PolishExpertConfig, rng: np.random.Generator, scene: PolishScene,
                 R_tcp_sensor=None) -> None:
        super().__init__(arm, ft, push, config, rng, R_tcp_sensor)
        c = config
        self.scene = scene
        self.force_target = uniform(rng, *c.force_target_n)
        self.speed = uniform(rng, *c.follow_speed)
        cov = uniform(rng, *c.coverage)
        P, N = np.asarray(scene.points, dtype=np.float64), np.asarray(scene.normals, dtype=np.float64)
        seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        margin = 0.5 * (1.0 - cov) * s[-1]
        self._s_knots, self._P, self._N = s, P, N
        self.s0, self.s1 = margin, s[-1] - margin
        self.s = self.s0
        self.depth = -c.approach_gap_m
        self._fn = 0.0
        self._ramp: Ramp | None = None

    def params(self) -> dict[str, float]:
        return {"force_target_n": self.force_target, "follow_speed": self.speed,
                "arc_length_m": float(self.s1 - self.s0)}

    def curve(self, s: float) -> tuple[Array, Array]:
        """Point (3,) and unit outward normal (3,) at arc length s (m) along the observed curve."""
        k = self._s_knots
        p = np.array([np.interp(s, k, self._P[:, i]) for i in range(3)])
        n = np.array([np.interp(s, k, self._N[:, i]) for i in range(3)])
        return p, n / np.linalg.norm(n)

    def tcp_at(self, s: float, depth: float) -> Array:
        """TCP (3,) putting the ball ``depth`` m into the surface at arc length s (negative: above it)."""
        p, n = self.curve(s)
        r = self.scene.tool_radius
        return p + (r - depth) * n + r * self.R_cmd[:, 2]

    def _move(self, stage: str, goal: Array, speed: float) -> None:
        self.enter(stage)
        self._ramp = Ramp(self.p_cmd, goal, speed, self.t)

    def begin(self) -> None:
        above = self.tcp_at(self.s0, -self.config.approach_gap_m) + np.array([0.0, 0.0, self.config.clearance_m])
        self._move("approach", above, self.config.move_speed)

    def _regulate(self) -> None:
        c = self.config
        self.depth += c.force_gain * (self.force_target - self._fn) * self.period
        self.depth = min(max(self.depth, -c.approach_gap_m), c.max_depth_m)

    def plan_step(self) -> Array:
        c = self.config
        _, n = self.curve(self.s)
        self._fn = 0.6 * self._fn + 0.4 * float(self.force @ n)  # light low-pass against sensor noise
        st = self.stage
        if st in ("approach", "lower", "lift"):
            p = self._ramp.at(self.t)
            if self._ramp.done(self.t):
                if st == "approach":
                    self._move("lower", self.tcp_at(self.s0, -c.approach_gap_m), 0.25 * c.move_speed)
                elif st == "lower":
                    self.tare(lambda: self.enter("descend"))
                else:
                    self.finish()
            return p
        if st == "descend":
            if self._fn > c.contact_force_n:
                self.enter("press")
            elif self.stage_time > c.descend_timeout_s:
                self._move("lift", self.p_cmd + np.array([0.0, 0.0, c.lift_m]), 0.5 * c.move_speed)
                return self.p_cmd
            else:
                self.depth = min(self.depth + c.descend_speed * self.period, c.max_depth_m)
            return self.tcp_at(self.s, self.depth)
        if st == "press":
            self._regulate()
            if self.stage_time >= c.press_s:
                self.enter("follow")
            return self.tcp_at(self.s, self.depth)
        if st == "follow":
            self._regulate()
            self.s = min(self.s + self.speed * self.period, self.s1)
            if self.s >= self.s1:
                self._move("lift", self.p_cmd + np.array([0.0, 0.0, c.lift_m]), 0.5 * c.move_speed)
            return self.tcp_at(self.s, self.depth)
        return self.p_cmd
