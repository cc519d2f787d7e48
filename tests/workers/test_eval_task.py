"""workers/eval_task.py helpers: the missed-grasps table states the ω its distances were measured with."""

from __future__ import annotations

import io
import json

import pyarrow.parquet as pq
import pytest

from graspgrid.scoring.metrics import OMEGA_GRASPGRID_V1, OMEGA_PAPER
from workers.eval_task import missed_table_bytes

MISSED = [{"index": 7, "distance": 0.25, "position": [0.01, 0.02, 0.03], "quat": [1.0, 0.0, 0.0, 0.0]}]


@pytest.mark.parametrize("omega", [OMEGA_PAPER, OMEGA_GRASPGRID_V1, 3.0])
def test_missed_table_names_its_omega(omega):
    table = pq.read_table(io.BytesIO(missed_table_bytes(MISSED, omega)))
    meta = table.schema.metadata
    assert float(meta[b"graspgrid.omega"]) == omega
    units = json.loads(meta[b"graspgrid.units"])
    assert f"omega = {omega!r} rad/m" in units and "1 mm == 1 deg" not in units
    assert table.column("reference_index").to_pylist() == [7] and table.column("quat_w").to_pylist() == [1.0]
