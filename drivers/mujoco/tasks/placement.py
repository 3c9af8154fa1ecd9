"""Randomized object placements of a task: typed poses on the table, regions, seed streams, JSON files.

A :class:`Placement` is what a task randomizes at the start of an episode: one
planar pose (x, y, yaw) on the table per randomized object, in the world frame
(= the robot base frame in the task scenes). No MuJoCo import here.

Seed streams: evaluation placements come from ``SeedSequence(EVAL_ENTROPY,
spawn_key=(EVAL_STREAM, k))`` and training placements from ``SeedSequence(seed,
spawn_key=(TRAINING_STREAM,))``; the spawn keys differ, so no training seed can
reproduce the evaluation stream.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import BaseModel, Field, model_validator

from lag_hw.errors import ConfigurationError

#: fixed entropy of the evaluation placement stream (never change: the JSON files depend on it)
EVAL_ENTROPY = 0x1A6F_2024
EVAL_STREAM = 0
TRAINING_STREAM = 1


def wrap_angle(a: float) -> float:
    """Angle (rad) wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class ObjectPose:
    """Planar pose of an object on the table: position x, y (m) and yaw about world z (rad)."""

    x: float
    y: float
    yaw: float

    def __post_init__(self) -> None:
        for k in ("x", "y", "yaw"):
            v = float(getattr(self, k))
            if not math.isfinite(v):
                raise ValueError(f"ObjectPose.{k} must be finite, got {v}")
            object.__setattr__(self, k, v)

    def matrix(self, z: float) -> np.ndarray:
        """``T_world_object`` (4, 4) with the object origin at height z (m)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        T = np.eye(4)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:3, 3] = (self.x, self.y, z)
        return T


@dataclass(frozen=True)
class Placement:
    """The randomized poses of one episode: ``poses`` = ((object name, ObjectPose), ...), sorted by name."""

    poses: tuple[tuple[str, ObjectPose], ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "poses", tuple(sorted(self.poses)))
        names = [n for n, _ in self.poses]
        if len(set(names)) != len(names):
            raise ValueError(f"placement names an object twice: {names}")

    @classmethod
    def of(cls, **poses: ObjectPose) -> "Placement":
        return cls(tuple(poses.items()))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.poses)

    def pose(self, name: str) -> ObjectPose:
        for n, p in self.poses:
            if n == name:
                return p
        raise ConfigurationError.unknown_name("object in placement", name, self.names)

    def to_json(self) -> dict[str, dict[str, float]]:
        return {n: {"x": p.x, "y": p.y, "yaw": p.yaw} for n, p in self.poses}

    @classmethod
    def from_json(cls, data: Mapping[str, Mapping[str, float]]) -> "Placement":
        try:
            return cls(tuple((n, ObjectPose(float(v["x"]), float(v["y"]), float(v["yaw"])))
                             for n, v in data.items()))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ConfigurationError(f"malformed placement {data!r}: needs "
                                     f"{{name: {{x, y, yaw}}}} ({exc})") from None


class PlacementRegion(BaseModel):
    """Where one object may be placed: uniform in x, y (m, world frame) and yaw (rad)."""

    model_config = {"extra": "forbid", "frozen": True}

    x: tuple[float, float]
    y: tuple[float, float]
    yaw: tuple[float, float] = (0.0, 0.0)

    @model_validator(mode="after")
    def _ordered(self) -> "PlacementRegion":
        for k in ("x", "y", "yaw"):
            lo, hi = getattr(self, k)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"{k} range must be finite with low <= high, got ({lo}, {hi})")
        if self.yaw[1] - self.yaw[0] >= 2.0 * math.pi:
            raise ValueError("yaw range must be narrower than 2 pi")
        return self

    def sample(self, rng: np.random.Generator) -> ObjectPose:
        return ObjectPose(*(float(rng.uniform(lo, hi)) for lo, hi in (self.x, self.y, self.yaw)))

    def contains(self, p: ObjectPose, tol: float = 1e-9) -> bool:
        return all(lo - tol <= v <= hi + tol for v, (lo, hi) in ((p.x, self.x), (p.y, self.y), (p.yaw, self.yaw)))

    def normalized(self, p: ObjectPose) -> np.ndarray:
        """(3,) coordinates of p in the unit cube of the region (a zero-width axis maps to 0)."""
        return np.array([(v - lo) / (hi - lo) if hi > lo else 0.0
                         for v, (lo, hi) in ((p.x, self.x), (p.y, self.y), (p.yaw, self.yaw))])


class PlacementTolerance(BaseModel):
    """How close a training placement may come to an evaluation one.

    Two placements are *too close* when, for every randomized object, the
    positions are within ``position_m`` (m) AND the yaws within ``yaw_rad`` (rad).
    """

    model_config = {"extra": "forbid", "frozen": True}

    position_m: float = Field(0.02, ge=0)
    yaw_rad: float = Field(0.2, ge=0)

    def too_close(self, a: Placement, b: Placement) -> bool:
        if a.names != b.names:
            return False
        for (_, p), (_, q) in zip(a.poses, b.poses):
            if math.hypot(p.x - q.x, p.y - q.y) >= self.position_m or abs(wrap_angle(p.yaw - q.yaw)) >= self.yaw_rad:
                return False
        return True


def evaluation_rng(task_index: int) -> np.random.Generator:
    """The fixed evaluation stream of the task with this index."""
    return np.random.default_rng(np.random.SeedSequence(EVAL_ENTROPY, spawn_key=(EVAL_STREAM, task_index)))


def training_rng(seed: int) -> np.random.Generator:
    """A training stream (any seed); disjoint from the evaluation streams by its spawn key."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(TRAINING_STREAM,)))


def sample(regions: Mapping[str, PlacementRegion], rng: np.random.Generator) -> Placement:
    """One placement, every object uniform in its region (objects drawn in name order)."""
    return Placement(tuple((n, regions[n].sample(rng)) for n in sorted(regions)))


def spread_placements(regions: Mapping[str, PlacementRegion], rng: np.random.Generator, count: int,
                      min_spacing: float = 0.15, max_tries: int = 100_000) -> tuple[Placement, ...]:
    """``count`` placements that cover the regions: uniform draws, each kept only if its normalized
    coordinates (unit cube per object) are at least ``min_spacing`` from every kept one."""
    kept: list[Placement] = []
    coords: list[np.ndarray] = []
    for _ in range(max_tries):
        p = sample(regions, rng)
        c = np.concatenate([regions[n].normalized(p.pose(n)) for n in sorted(regions)])
        if all(np.linalg.norm(c - k) >= min_spacing for k in coords):
            kept.append(p)
            coords.append(c)
            if len(kept) == count:
                return tuple(kept)
    raise ConfigurationError(f"could not spread {count} placements with spacing {min_spacing} "
                             f"in {max_tries} draws; lower min_spacing")


def write_placements(path: Path, task: str, regions: Mapping[str, PlacementRegion],
                     placements: Sequence[Placement], generator: Mapping[str, object]) -> None:
    head = {
        "task": task,
        "generator": dict(generator),
        "regions": {n: r.model_dump() for n, r in sorted(regions.items())},
    }
    lines = [f" {json.dumps(k)}: {json.dumps(v)}," for k, v in head.items()]
    rows = ",\n".join(f"  {json.dumps(p.to_json())}" for p in placements)
    Path(path).write_text("{\n" + "\n".join(lines) + '\n "placements": [\n' + rows + "\n ]\n}\n")


def load_placements(path: Path, task: str, regions: Mapping[str, PlacementRegion]) -> tuple[Placement, ...]:
    """The placements of a JSON file written by :func:`write_placements`, checked against the task.

    Raises ConfigurationError if the file is missing or malformed, belongs to another task, or
    was generated for other regions than the task's configured ones.
    """
    try:
        doc = json.loads(Path(path).read_text())
        file_task, file_regions, raw = doc["task"], doc["regions"], doc["placements"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigurationError(f"cannot read evaluation placements {str(path)!r}: {exc}") from None
    if file_task != task:
        raise ConfigurationError(f"{str(path)!r} holds placements of task {file_task!r}, not {task!r}")
    want = {n: r.model_dump() for n, r in regions.items()}
    have = {n: {k: tuple(v) for k, v in r.items()} for n, r in file_regions.items()}
    if have != want:
        raise ConfigurationError(f"{str(path)!r} was generated for regions {have}, the task is configured "
                                 f"with {want}; use the default regions or regenerate the file "
                                 f"(python -m drivers.mujoco.tasks.generate {task} --out <file>)")
    placements = tuple(Placement.from_json(p) for p in raw)
    for i, p in enumerate(placements):
        if set(p.names) != set(regions) or not all(regions[n].contains(p.pose(n)) for n in p.names):
            raise ConfigurationError(f"{str(path)!r}: placement {i} {p.to_json()} is outside the regions {want}")
    return placements
