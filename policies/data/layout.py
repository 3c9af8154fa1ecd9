"""On-disk layout of a dataset and the crash-safety protocol, shared by writer and reader.

::

    <dataset>/zarr.json              root group, attribute "lag_hw_dataset" = {schema_version, schema}
    <dataset>/episodes/ep_000000/    committed episodes (zarr groups, attribute complete = true)
    <dataset>/partial/ep_000003/     the episode being recorded (or left by a crash)

An episode is recorded under ``partial/``; once every array is flushed and its
attributes (``complete`` last) are written, the directory is renamed into
``episodes/``. ``rename(2)`` is atomic, so a reader sees an episode entirely or not
at all: a recorder killed mid-episode leaves earlier episodes untouched and the
partial one only under ``partial/``, which the next writer deletes. One writer at a time:
it holds an ``flock`` on the dataset directory, which the kernel drops when its process dies.
"""

from __future__ import annotations

import fcntl
import os
import re
import shutil
from pathlib import Path

import zarr
from pydantic import ValidationError
from zarr.storage import LocalStore

from policies.data.errors import (DatasetLockedError, DatasetNotFoundError, NotADatasetError,
                                  SchemaMismatchError, SchemaVersionError)
from policies.data.schema import HEADER_KEY, SCHEMA_VERSION, DatasetSchema

EPISODES = "episodes"
PARTIAL = "partial"
_EPISODE_NAME = re.compile(r"^ep_(\d{6})$")


def episode_name(index: int) -> str:
    return f"ep_{index:06d}"


def episode_index(name: str) -> int | None:
    """Index of a directory named ``ep_NNNNNN``, else None."""
    m = _EPISODE_NAME.match(name)
    return int(m.group(1)) if m else None


def read_schema(root: Path) -> DatasetSchema:
    """Validate the header of an existing dataset at ``root`` and return its schema."""
    if not root.exists():
        raise DatasetNotFoundError(f"dataset {str(root)!r} does not exist; "
                                   f"record one with 'lag-hw collect --task TASK --out DIR' "
                                   f"(or from Python with policies.data.DatasetWriter(path, schema))")
    if not root.is_dir() or not (root / "zarr.json").is_file():
        raise NotADatasetError(f"{str(root)!r} is not a lag-hw dataset: expected a zarr v3 directory store "
                               f"(a directory with zarr.json) written by policies.data.DatasetWriter")
    try:
        attrs = zarr.open_group(LocalStore(root, read_only=True), mode="r").attrs.asdict()
    except Exception as exc:  # noqa: BLE001 - any unreadable root is "not a dataset"
        raise NotADatasetError(f"{str(root)!r} is not a readable zarr v3 group: {exc}") from exc
    header = attrs.get(HEADER_KEY)
    if not isinstance(header, dict) or "schema_version" not in header or "schema" not in header:
        raise NotADatasetError(f"{str(root)!r} is a zarr group but not a lag-hw dataset "
                               f"(no {HEADER_KEY!r} attribute with schema_version and schema)")
    version = header["schema_version"]
    if version != SCHEMA_VERSION:
        raise SchemaVersionError(f"dataset {str(root)!r} has schema version {version!r}; this lag-hw reads and "
                                 f"writes version {SCHEMA_VERSION} only (convert it or use a matching lag-hw)")
    try:
        return DatasetSchema.model_validate(header["schema"])
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise NotADatasetError(f"dataset {str(root)!r} has an invalid schema in its header: {problems}") from exc


def create_or_check(root: Path, schema: DatasetSchema) -> None:
    """Create a dataset at ``root`` (absent or an empty directory), or check an existing one has ``schema``."""
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        stored = read_schema(root)
        diff = stored.differences(schema)
        if diff:
            raise SchemaMismatchError(f"dataset {str(root)!r} was recorded with another schema; "
                                      f"dataset != writer: " + "; ".join(diff))
        for sub in (EPISODES, PARTIAL):  # absent only if a writer died while creating the dataset
            if not (root / sub / "zarr.json").is_file():
                zarr.open_group(LocalStore(root), path=sub, mode="a")
        return
    store = LocalStore(root)
    header = {HEADER_KEY: {"schema_version": SCHEMA_VERSION, "schema": schema.model_dump(mode="json")}}
    zarr.open_group(store, mode="w-", attributes={"title": "lag-hw demonstrations", **header})
    for sub in (EPISODES, PARTIAL):
        zarr.open_group(store, path=sub, mode="w-")


def committed(root: Path) -> list[tuple[int, str]]:
    """(index, name) of the committed episodes under ``episodes/``, in index order."""
    d = root / EPISODES
    if not d.is_dir():
        return []
    found = ((episode_index(n), n) for n in os.listdir(d) if (d / n / "zarr.json").is_file())
    return sorted((i, n) for i, n in found if i is not None)


def partial_names(root: Path) -> list[str]:
    """Episodes left under ``partial/`` (in progress, or abandoned by a crash)."""
    d = root / PARTIAL
    return sorted(n for n in os.listdir(d) if (d / n).is_dir()) if d.is_dir() else []


def remove_partials(root: Path) -> list[str]:
    """Delete every partial episode (only call while holding the writer lock); returns their names."""
    names = partial_names(root)
    for n in names:
        shutil.rmtree(root / PARTIAL / n)
    return names


class WriterLock:
    """Exclusive ``flock`` on the dataset directory itself (no lock file to clutter the zarr hierarchy).

    The kernel drops it when the holding process dies, so a crashed recorder never leaves a stale lock.
    """

    def __init__(self, root: Path) -> None:
        self._fd: int | None = os.open(root, os.O_RDONLY | os.O_DIRECTORY)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.release()
            raise DatasetLockedError(f"dataset {str(root)!r} is open in another DatasetWriter (a live process "
                                     f"holds the directory's flock); one writer per dataset") from None

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor releases the flock
            self._fd = None

    @property
    def held(self) -> bool:
        return self._fd is not None


def fsync_tree(path: Path) -> None:
    """fsync every file and directory under ``path`` (survive power loss, not only a killed process)."""
    for dirpath, _dirs, files in os.walk(path):
        for name in files:
            fd = os.open(os.path.join(dirpath, name), os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        fsync_dir(Path(dirpath))


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
