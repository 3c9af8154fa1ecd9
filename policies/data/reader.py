"""Dataset reader: ``Dataset(path)`` -> committed episodes as typed streams of numpy arrays.

Low-dim streams (arm, F/T, targets) load in full when an episode is opened; images
stay in zarr and load one frame at a time (``episode.rgbd["wrist"].frame(i)``).
A ``Dataset`` is a snapshot of the committed episodes at open time (a writer may
keep appending; open a new ``Dataset`` to see them). Episodes still under
``partial/`` (being recorded, or left by a crash) are never listed as episodes;
:meth:`Dataset.incomplete` names them.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np
import zarr
from numpy.typing import NDArray
from zarr.storage import LocalStore

from lag_hw.types import CameraIntrinsics, RGBDFrame
from policies.data import layout
from policies.data.errors import DatasetError
from policies.data.schema import DatasetSchema, EpisodeMeta

F64 = NDArray[np.float64]
RowsT = TypeVar("RowsT", bound="_Rows")


class _Rows:
    """A stream whose array fields all have the sample index first; ``take`` picks rows."""

    t: F64

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def take(self: RowsT, idx: NDArray[np.intp]) -> RowsT:
        """The same stream restricted to rows ``idx`` (any integer index array)."""
        return dataclasses.replace(self, **{f.name: getattr(self, f.name)[idx] for f in dataclasses.fields(self)
                                            if isinstance(getattr(self, f.name), np.ndarray)})


@dataclass(frozen=True)
class ArmStream(_Rows):
    """t (N,) s; q, dq, tau (N, dof) rad, rad/s, N m; T_base_tcp (N, 4, 4); gripper (N,) m, NaN if not reported."""

    t: F64
    q: F64
    dq: F64
    tau: F64
    T_base_tcp: F64
    gripper: F64


@dataclass(frozen=True)
class WrenchStream(_Rows):
    """t (N,) s; force (N, 3) N; torque (N, 3) N m in ``frame``; valid (N,) bool; status (N,) raw status words."""

    t: F64
    force: F64
    torque: F64
    valid: NDArray[np.bool_]
    status: NDArray[np.uint32]
    frame: str = "ft_sensor"

    @property
    def wrench(self) -> F64:
        """(N, 6) [force; torque]."""
        return np.concatenate([self.force, self.torque], axis=1)


@dataclass(frozen=True)
class TargetStream(_Rows):
    """Commanded targets: t (K,) s; T_base_tcp (K, 4, 4); gripper (K,) (NaN: no gripper command)."""

    t: F64
    T_base_tcp: F64
    gripper: F64


@dataclass(frozen=True)
class RGBDStream:
    """Frames of one camera. t (M,) s, frame_index (M,), intrinsics (M, 4) [fx, fy, cx, cy] px and
    T_base_camera (M, 4, 4) are in memory; ``rgb`` (M, H, W, 3) uint8 and ``depth`` (M, H, W) float32 m
    are zarr arrays, read lazily (``rgb[i]``, ``rgb[a:b]``)."""

    camera: str
    t: F64
    frame_index: NDArray[np.int64]
    intrinsics: F64
    T_base_camera: F64
    rgb: zarr.Array
    depth: zarr.Array

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def frame(self, i: int) -> RGBDFrame:
        """Frame i as the typed sample the camera produced (reads its images now)."""
        if not -len(self) <= i < len(self):
            raise IndexError(f"camera {self.camera!r} has {len(self)} frames, no frame {i}")
        fx, fy, cx, cy = self.intrinsics[i]
        h, w = self.depth.shape[1:]
        return RGBDFrame(t=float(self.t[i]), rgb=self.rgb[i], depth=self.depth[i],
                         intrinsics=CameraIntrinsics(fx=float(fx), fy=float(fy), cx=float(cx), cy=float(cy),
                                                     width=int(w), height=int(h)),
                         T_base_camera=self.T_base_camera[i], camera=self.camera,
                         frame_index=int(self.frame_index[i]))


@dataclass(frozen=True)
class EpisodeInfo:
    """What ``Dataset.episodes()`` lists without loading any stream: index, metadata, samples per stream."""

    index: int
    meta: EpisodeMeta
    counts: dict[str, int]


@dataclass(frozen=True)
class Episode:
    """One committed episode. ``rgbd`` maps camera names to their lazily read frames."""

    index: int
    meta: EpisodeMeta
    arm: ArmStream
    ft: WrenchStream
    target: TargetStream
    rgbd: dict[str, RGBDStream]

    @property
    def duration(self) -> float:
        """Time (s) from the first to the last arm sample (0 for fewer than two)."""
        return float(self.arm.t[-1] - self.arm.t[0]) if len(self.arm) > 1 else 0.0


def _load(g: zarr.Group, *names: str) -> list[np.ndarray]:
    out = []
    for n in names:
        a = g[n][...]
        a.flags.writeable = False
        out.append(a)
    return out


class Dataset:
    """Read access to a dataset written by :class:`policies.data.writer.DatasetWriter`.

    Raises DatasetNotFoundError (no such path), NotADatasetError (not a lag-hw dataset)
    or SchemaVersionError (written by an incompatible version) on open.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.root = Path(path)
        self.schema: DatasetSchema = layout.read_schema(self.root)
        self._groups: list[zarr.Group] = []
        self._infos: list[EpisodeInfo] = []
        for index, name in layout.committed(self.root):
            g = zarr.open_group(LocalStore(self.root / layout.EPISODES / name, read_only=True), mode="r")
            attrs = g.attrs.asdict()
            if attrs.get("complete") is not True:
                continue  # not written by our commit protocol (e.g. copied by hand mid-write): never trust it
            self._groups.append(g)
            self._infos.append(EpisodeInfo(index, EpisodeMeta.model_validate(attrs["meta"]),
                                           {k: int(v) for k, v in attrs["counts"].items()}))

    def __len__(self) -> int:
        return len(self._infos)

    def episodes(self) -> list[EpisodeInfo]:
        """The committed episodes, in recording order (cheap: reads metadata only)."""
        return list(self._infos)

    def incomplete(self) -> list[str]:
        """Names of episodes under ``partial/``: being recorded now, or left by a killed recorder."""
        return layout.partial_names(self.root)

    def episode(self, i: int) -> Episode:
        """The i-th committed episode (0-based position in :meth:`episodes`; negative counts from the end)."""
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"dataset {str(self.root)!r} has {n} committed episodes, no episode {i}")
        g, info = self._groups[i], self._infos[i]
        try:
            arm = ArmStream(*_load(g["arm"], "t", "q", "dq", "tau", "T_base_tcp", "gripper"))
            ft = WrenchStream(*_load(g["ft"], "t", "force", "torque", "valid", "status"), frame=self.schema.ft_frame)
            target = TargetStream(*_load(g["target"], "t", "T_base_tcp", "gripper"))
            rgbd = {}
            for cam in self.schema.cameras:
                c = g[f"rgbd/{cam.name}"]
                rgbd[cam.name] = RGBDStream(cam.name, *_load(c, "t", "frame_index", "intrinsics", "T_base_camera"),
                                            rgb=c["rgb"], depth=c["depth"])
        except KeyError as exc:
            raise DatasetError(f"episode {info.index} of {str(self.root)!r} lacks array {exc}; "
                               f"the dataset is damaged") from exc
        return Episode(info.index, info.meta, arm, ft, target, rgbd)

    def __iter__(self) -> Iterator[Episode]:
        for i in range(len(self)):
            yield self.episode(i)
