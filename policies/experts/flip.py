"""The Flip expert: push the box low against the step, feel it stop, then push high to tip it over.

Plan from one look at the scene (:class:`FlipScene`: box pose and size, the step's face and
height, the tool's ball radius), then stages driven by the measured push force
``f_push = -force_x`` (the box pushes back on the tool along -x, the push direction is +x):

    approach   above a point behind the box, on the line through its centre along +x
    descend    down to the low push height (ball centre below the step's edge)
    push_low   advance along +x (target at most ``max_lead`` ahead of the measured TCP); the box
               slides until it meets the step; ``f_push`` above ``stall_force_n`` for
               ``stall_ticks`` ticks = it stopped there
    back_off   retract ``back_off_m`` along -x
    raise      up to the high push height (contact above the box's centre of mass)
    push_high  advance along +x again: ``f_push`` rises while the box pivots about the step's
               edge and drops to ~0 when it falls over; ``f_push`` below ``release_force_n`` for
               ``release_ticks`` ticks after contact, with the TCP past the stall point = flipped
    lift       straight up (the ball may rest on the tipped box)
    retreat    back; then hold (done)

The sensor is zeroed (``tare``) in free space before each push.

The force switches use only the F/T reading; the privileged scene is read once before the start.
Randomized per episode: low / high push heights, push speeds, a lateral offset.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from pydantic import Field

from policies.experts.base import Array, Expert, ExpertConfig, Ramp, uniform

if TYPE_CHECKING:
    from drivers.mujoco.sim import MujocoSimulation
    from drivers.mujoco.tasks.flip import FlipTask

Range = tuple[float, float]


@dataclass(frozen=True)
class FlipScene:
    """What the operator sees before the episode (m, rad, base frame): the box centre (x, y) and yaw,
    its half extents (3,), the x of the step's near face, the step's height and the tool's ball radius."""

    box_xy: tuple[float, float]
    box_yaw: float
    box_half: tuple[float, float, float]
    target_face_x: float
    target_height: float
    tool_radius: float

    @classmethod
    def observe(cls, task: FlipTask, sim: MujocoSimulation, tool_geom: str = "tool_tip") -> "FlipScene":
        """The privileged look, once at the start of an episode."""
        box = task.object_pose(sim, "box")
        R = box.rotation
        half = task.box_half_size(sim)
        return cls(box_xy=(float(box.position[0]), float(box.position[1])),
                   box_yaw=float(np.arctan2(R[1, 0], R[0, 0])), box_half=tuple(float(h) for h in half),
                   target_face_x=task.target_face_x(sim), target_height=task.target_height(sim),
                   tool_radius=float(sim.model.geom_size[sim.id_of("geom", tool_geom)][0]))


class FlipExpertConfig(ExpertConfig):
    """Flip expert options: heights are of the TCP (the ball's lowest point), m; speeds m/s; forces N.
    Ranges (lo, hi) are drawn uniformly per episode."""

    safe_z: float = Field(0.12, gt=0)
    move_speed: float = Field(0.2, gt=0, le=0.25)
    low_z: Range = (0.002, 0.004)
    high_z: Range = (0.036, 0.044)
    push_speed: Range = (0.04, 0.07)
    flip_speed: Range = (0.03, 0.05)
    lateral_offset_m: Range = (-0.003, 0.003)
    standoff_m: float = Field(0.03, gt=0, description="gap between ball and box before the low push")
    max_lead_m: float = Field(0.02, gt=0, description="target at most this far ahead of the measured TCP")
    stall_force_n: float = Field(3.0, gt=0)
    stall_ticks: int = Field(3, ge=1)
    contact_force_n: float = Field(0.5, gt=0)
    release_force_n: float = Field(0.3, gt=0)
    release_ticks: int = Field(5, ge=1)
    back_off_m: float = Field(0.02, gt=0)
    follow_through_m: float = Field(0.03, description="push_high ends at most this far past the step's face")
    push_timeout_s: float = Field(8.0, gt=0)
    steer_gain: float = Field(2.0, description="lateral speed per rad of contact-normal angle, in push speeds")
    steer_force_n: float = Field(0.3, gt=0, description="push force above which the contact normal is trusted")


class FlipExpert(Expert):
    """Scripted Flip demonstrations (see the module docstring)."""

    config: FlipExpertConfig

    def __init__(self, arm, ft, push, config: FlipExpertConfig, rng: np.random.Generator, scene: FlipScene,
                 R_tcp_sensor=None) -> None:
        super().__init__(arm, ft, push, config, rng, R_tcp_sensor)
        c = config
        self.scene = scene
        self.low_z, self.high_z = uniform(rng, *c.low_z), uniform(rng, *c.high_z)
        self.push_speed, self.flip_speed = uniform(rng, *c.push_speed), uniform(rng, *c.flip_speed)
        self.y = scene.box_xy[1] + uniform(rng, *c.lateral_offset_m)
        bx, yaw = scene.box_xy[0], scene.box_yaw
        # the line y = const through the centre meets the box's rear face at half_x / cos(yaw) behind it
        x_rear = bx - scene.box_half[0] / max(np.cos(yaw), 0.5)
        self.x_start = x_rear - scene.tool_radius - c.standoff_m
        self.x_stall: float | None = None
        self._count = 0
        self._contact = False
        self._phi = 0.0
        self._ramp: Ramp | None = None

    def params(self) -> dict[str, float]:
        return {"low_z": self.low_z, "high_z": self.high_z, "push_speed": self.push_speed,
                "flip_speed": self.flip_speed, "y": self.y}

    def _move(self, stage: str, goal: Array, speed: float) -> None:
        self.enter(stage)
        self._ramp = Ramp(self.p_cmd, goal, speed, self.t)

    def begin(self) -> None:
        self._move("approach", np.array([self.x_start, self.y, self.config.safe_z]), self.config.move_speed)

    def _advance(self, speed: float, x_max: float, steer: bool = False) -> Array:
        """Move the target along +x at ``speed``, never more than max_lead ahead of the TCP.

        ``steer``: also move sideways to keep pushing through the box's centre. The measured contact
        force gives the angle phi of the face being pushed (its normal, about z); a box turning by phi
        is turned back by pushing off-centre on the side it turned towards: v_y = gain phi speed.
        """
        c = self.config
        x = min(self.p_cmd[0] + speed * self.period, self.tcp[0] + c.max_lead_m, x_max)
        y = self.p_cmd[1]
        if steer:
            f = self.force
            if -f[0] > c.steer_force_n:
                self._phi = 0.7 * self._phi + 0.3 * float(np.arctan2(-f[1], -f[0]))
                vy = float(np.clip(c.steer_gain * self._phi, -1.0, 1.0)) * speed
                y += vy * self.period
        return np.array([max(x, self.p_cmd[0]), y, self.p_cmd[2]])

    def plan_step(self) -> Array:
        c, s = self.config, self.scene
        f_push = -float(self.force[0])
        st = self.stage
        if st in ("approach", "descend", "back_off", "raise", "lift", "retreat"):
            p = self._ramp.at(self.t)
            if self._ramp.done(self.t):
                if st == "approach":
                    self._move("descend", np.array([self.x_start, self.y, self.low_z]), 0.5 * c.move_speed)
                elif st == "descend":
                    self.tare(lambda: self.enter("push_low"))
                elif st == "back_off":
                    self._move("raise", np.array([p[0], self.y, self.high_z]), 0.5 * c.move_speed)
                elif st == "raise":
                    self._count, self._contact = 0, False
                    self.tare(lambda: self.enter("push_high"))
                elif st == "lift":
                    self._move("retreat", np.array([p[0] - 0.05, self.y, c.safe_z]), c.move_speed)
                else:
                    self.finish()
            return p
        if st == "push_low":
            self._count = self._count + 1 if f_push > c.stall_force_n else 0
            stalled = self._count >= c.stall_ticks
            if stalled or self.stage_time > c.push_timeout_s:
                self.x_stall = float(self.tcp[0])
                self.y = float(self.p_cmd[1])
                self._move("back_off", np.array([self.x_stall - c.back_off_m, self.y, self.low_z]),
                           0.5 * c.move_speed)
                return self._ramp.at(self.t)
            return self._advance(self.push_speed, s.target_face_x + 0.02, steer=True)
        if st == "push_high":
            x_end = s.target_face_x + c.follow_through_m
            if f_push > c.contact_force_n:
                self._contact = True
            past = self.x_stall is None or self.tcp[0] > self.x_stall + 0.01
            self._count = self._count + 1 if (self._contact and past and f_push < c.release_force_n) else 0
            p = self._advance(self.flip_speed, x_end)
            if self._count >= c.release_ticks or p[0] >= x_end or self.stage_time > c.push_timeout_s:
                # straight up first: the ball may rest on the tipped box, pulling back would drag it
                self._move("lift", np.array([p[0], self.y, c.safe_z]), 0.5 * c.move_speed)
            return p
        return self.p_cmd
