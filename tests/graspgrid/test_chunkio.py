"""Chunk Parquet files: schema, metadata, atomic replacement, idempotency, and dataset reads."""

from __future__ import annotations

import os

import numpy as np
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

from graspgrid.errors import ChunkFileError
from graspgrid.filtering.exact import Outcome
from graspgrid.geometry.grid import GridSpec
from graspgrid.io.chunkio import CHUNK_SCHEMA, SIM_COLUMNS, chunk_relpath, read_chunk
from graspgrid.objects.catalog import resolve_object
from graspgrid.pipeline import ChunkProcessor, file_sha256

SPEC = GridSpec(step=0.02, so3_level=1, chunk_size=2000)


@pytest.fixture(scope="module")
def proc():
    return ChunkProcessor(resolve_object("builtin:box"), SPEC)


def test_chunk_file_schema_and_metadata(proc, tmp_path):
    s = proc.process(2, tmp_path)
    table, meta = read_chunk(s.path)
    assert table.schema.names == CHUNK_SCHEMA.names
    assert meta.object_id == proc.obj.object_id and meta.grid_hash == SPEC.content_hash()
    assert (meta.id_start, meta.id_stop) == proc.plan.chunk_range(2)
    assert sum(meta.counts.values()) == s.poses == meta.id_stop - meta.id_start
    assert table.num_rows == meta.counts["feasible"] == s.rows > 0
    assert set(table.column("outcome").to_pylist()) == {"feasible"}
    for col in SIM_COLUMNS:
        assert table.column(col).null_count == table.num_rows  # filled by the simulation stage
    # rows are the chunk's poses, exactly
    ids = table.column("grasp_id").to_numpy()
    o, pos, q = proc.plan.poses(ids)
    np.testing.assert_array_equal(table.column("orientation_index").to_numpy(), o)
    np.testing.assert_array_equal(np.column_stack([table.column(c).to_numpy() for c in ("position_x", "position_y", "position_z")]), pos)
    np.testing.assert_array_equal(np.column_stack([table.column(c).to_numpy() for c in ("quat_w", "quat_x", "quat_y", "quat_z")]), q)
    # units are recorded with the columns
    assert table.schema.field("position_x").metadata[b"unit"] == b"m"


def test_include_rejected_writes_every_pose(tmp_path):
    p = ChunkProcessor(resolve_object("builtin:box"), SPEC, include_rejected=True)
    s = p.process(1, tmp_path)
    table, meta = read_chunk(s.path)
    assert table.num_rows == s.poses
    counts = {k: table.column("outcome").to_pylist().count(k) for k in ("feasible", "empty", "collision")}
    assert counts == meta.counts


def test_rerun_replaces_the_file_byte_for_byte(proc, tmp_path):
    a = proc.process(3, tmp_path)
    before = file_sha256(a.path)
    b = proc.process(3, tmp_path)
    assert a.path == b.path and before == file_sha256(b.path) == b.sha256
    files = list(os.listdir(os.path.dirname(a.path)))
    assert files == [os.path.basename(a.path)]  # no temporaries, no duplicates


def test_dataset_of_chunks_has_unique_ids(proc, tmp_path):
    for k in range(proc.plan.num_chunks):
        proc.process(k, tmp_path)
    proc.process(0, tmp_path)  # a chunk that ran twice
    d = ds.dataset(tmp_path, format="parquet", partitioning="hive")
    t = d.to_table()
    ids = t.column("grasp_id").to_numpy()
    assert len(ids) == len(np.unique(ids))
    total = sum(read_chunk(f)[1].counts["feasible"] for f in d.files)
    assert len(ids) == total
    assert set(t.column("object_id").to_pylist()) == {proc.obj.object_id}


def test_a_failed_write_leaves_the_old_file(proc, tmp_path, monkeypatch):
    s = proc.process(4, tmp_path)
    before = file_sha256(s.path)

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(pq, "write_table", boom)  # fault injected mid-write
    from graspgrid.errors import StoreUnavailableError

    with pytest.raises(StoreUnavailableError, match="disk full"):
        proc.process(4, tmp_path)
    assert file_sha256(s.path) == before
    assert os.listdir(os.path.dirname(s.path)) == [os.path.basename(s.path)]


def test_reading_a_non_chunk_file_is_a_typed_error(tmp_path):
    bad = tmp_path / "x.parquet"
    bad.write_bytes(b"PAR1 not really")
    with pytest.raises(ChunkFileError):
        read_chunk(bad)
    import pyarrow as pa

    plain = tmp_path / "plain.parquet"
    pq.write_table(pa.table({"a": [1]}), plain)
    with pytest.raises(ChunkFileError):
        read_chunk(plain)


@pytest.mark.parametrize("oid,gh,k", [("../x", "ab", 1), ("ab", "a/b", 1), ("ab", "cd", -1), ("", "cd", 0)])
def test_paths_accept_ids_and_numbers_only(oid, gh, k):
    with pytest.raises(ChunkFileError):
        chunk_relpath(oid, gh, k)


def test_outcome_codes_are_stable():
    assert [o.value for o in Outcome] == [0, 1, 2]


def test_version_1_files_without_unstable_reasons_stay_readable(proc, tmp_path):
    """A chunk file written before sim_unstable_reason existed reads with that column all null."""
    import json

    s = proc.process(2, tmp_path)
    table = pq.read_table(s.path)
    kv = dict(table.schema.metadata)
    kv[b"graspgrid.schema_version"] = json.dumps(1).encode()
    old = table.drop_columns(["sim_unstable_reason"]).replace_schema_metadata(kv)
    path = tmp_path / "old.parquet"
    pq.write_table(old, path)
    back, meta = read_chunk(path)
    assert back.schema.names == CHUNK_SCHEMA.names and back.num_rows == table.num_rows > 0
    assert back.column("sim_unstable_reason").null_count == back.num_rows
    assert meta.object_id == proc.obj.object_id
    kv[b"graspgrid.schema_version"] = json.dumps(99).encode()
    pq.write_table(old.replace_schema_metadata(kv), path)
    with pytest.raises(ChunkFileError, match="schema version"):
        read_chunk(path)
