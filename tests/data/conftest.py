"""Fixtures of the dataset tests: a small recorded dataset (two synthetic episodes), shared read-only."""

from __future__ import annotations

from pathlib import Path

import pytest

from policies.data import DatasetWriter
from tests.data import synthetic


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("data") / "demos.zarr"
    with DatasetWriter(path, synthetic.SCHEMA, flush_every_s=0.25, durable=False) as w:
        for e in range(2):
            with w.episode(synthetic.meta(e)) as ep:
                synthetic.record_episode(ep, e)
    return path
