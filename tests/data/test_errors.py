"""Helpful errors when opening: missing path, not a lag-hw dataset, schema version or schema mismatch, lock."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import zarr

from lag_hw.errors import LagHwError
from policies.data import (SCHEMA_VERSION, Dataset, DatasetLockedError, DatasetNotFoundError, DatasetSchema,
                           DatasetWriter, NotADatasetError, SchemaMismatchError, SchemaVersionError)
from tests.data import synthetic


def test_missing_path(tmp_path: Path) -> None:
    with pytest.raises(DatasetNotFoundError, match=r"does not exist; record one with .*DatasetWriter") as err:
        Dataset(tmp_path / "nope.zarr")
    assert isinstance(err.value, LagHwError) and isinstance(err.value, FileNotFoundError)


def test_plain_directory_is_not_a_dataset(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(NotADatasetError, match="expected a zarr v3 directory store"):
        Dataset(tmp_path)
    with pytest.raises(NotADatasetError):
        DatasetWriter(tmp_path, synthetic.SCHEMA)  # never writes into a foreign directory
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_a_file_is_not_a_dataset(tmp_path: Path) -> None:
    (tmp_path / "x.zarr").write_text("")
    with pytest.raises(NotADatasetError):
        Dataset(tmp_path / "x.zarr")


def test_foreign_zarr_group_is_not_a_dataset(tmp_path: Path) -> None:
    zarr.open_group(tmp_path / "other.zarr", mode="w", attributes={"title": "someone else's"})
    with pytest.raises(NotADatasetError, match="no 'lag_hw_dataset' attribute"):
        Dataset(tmp_path / "other.zarr")


def _set_header(path: Path, **header: object) -> None:
    meta_file = path / "zarr.json"
    meta = json.loads(meta_file.read_text())
    meta["attributes"]["lag_hw_dataset"].update(header)
    meta_file.write_text(json.dumps(meta))


def test_schema_version_mismatch(tmp_path: Path) -> None:
    path = tmp_path / "d.zarr"
    DatasetWriter(path, synthetic.SCHEMA, durable=False).close()
    _set_header(path, schema_version=SCHEMA_VERSION + 1)
    with pytest.raises(SchemaVersionError, match=f"schema version {SCHEMA_VERSION + 1}.*version {SCHEMA_VERSION} only"):
        Dataset(path)
    with pytest.raises(SchemaVersionError):
        DatasetWriter(path, synthetic.SCHEMA)


def test_corrupt_schema_in_header(tmp_path: Path) -> None:
    path = tmp_path / "d.zarr"
    DatasetWriter(path, synthetic.SCHEMA, durable=False).close()
    _set_header(path, schema={"dof": -1})
    with pytest.raises(NotADatasetError, match="invalid schema.*dof"):
        Dataset(path)


def test_appending_with_another_schema(tmp_path: Path) -> None:
    path = tmp_path / "d.zarr"
    DatasetWriter(path, synthetic.SCHEMA, durable=False).close()
    other = synthetic.SCHEMA.model_copy(update={"dof": 7, "ft_frame": "tcp"})
    with pytest.raises(SchemaMismatchError, match=r"dof: 3 != 7; ft_frame: 'ft_sensor' != 'tcp'"):
        DatasetWriter(path, other)


def test_schema_validation_names_the_field() -> None:
    with pytest.raises(ValueError, match=r"cameras\.0\.width"):
        DatasetSchema.model_validate({"dof": 7, "cameras": [{"name": "wrist", "width": 0, "height": 4}]})
    with pytest.raises(ValueError, match="camera names must be unique"):
        DatasetSchema.model_validate({"dof": 7, "cameras": [{"name": "a", "width": 2, "height": 2}] * 2})


def test_one_writer_per_dataset(tmp_path: Path) -> None:
    path = tmp_path / "d.zarr"
    with DatasetWriter(path, synthetic.SCHEMA, durable=False):
        with pytest.raises(DatasetLockedError, match="open in another DatasetWriter.*one writer per dataset"):
            DatasetWriter(path, synthetic.SCHEMA, durable=False)
    DatasetWriter(path, synthetic.SCHEMA, durable=False).close()  # released on close
