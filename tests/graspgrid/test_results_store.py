"""The results store: atomic chunk writes on a local directory and on S3 (a real moto server),
fault injection at the four points of a write, the dataset read back with pyarrow, DuckDB, pandas."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys

import duckdb
import pandas as pd
import pyarrow.parquet as pq
import pytest

from graspgrid.errors import ChunkFileError
from graspgrid.filtering.exact import FeasibilityFilter, outcome_counts
from graspgrid.geometry.grid import GridPlan, GridSpec
from graspgrid.io.chunkio import ChunkMeta, chunk_table, read_chunk
from graspgrid.io.results_store import FAULT_EXIT_CODE, FAULT_POINTS, ChunkManifest, ResultsStore, StoredChunk, redact_uri
from graspgrid.objects.catalog import resolve_object
from tests.ray_helpers import PROJECT_ROOT, TINY, MotoServer

JOB = "0123456789abcdef0123456789abcdef"


@pytest.fixture(scope="module")
def box_chunks():
    obj = resolve_object("builtin:box")
    spec = GridSpec(**TINY)
    plan = GridPlan.build(obj.bounds, spec)
    flt = FeasibilityFilter(obj, spec.gripper_description())
    out = []
    for k in range(4):
        c = plan.chunk(k)
        o = flt.classify(c.positions, c.quats)
        meta = ChunkMeta(
            object_id=obj.object_id,
            grid_spec=spec.to_dict(),
            grid_hash=spec.content_hash(),
            chunk=k,
            id_start=int(c.ids[0]),
            id_stop=int(c.ids[-1]) + 1,
            counts=outcome_counts(o),
            include_rejected=False,
        )
        out.append((chunk_table(c, o), meta))
    return obj, out


def _write_all(store, box_chunks):
    return [store.write_chunk_table(JOB, t, m) for t, m in box_chunks[1]]


def test_local_roundtrip_dataset_duckdb_pandas(tmp_path, box_chunks):
    store = ResultsStore(tmp_path / "st")
    stored = _write_all(store, box_chunks)
    rows = sum(t.num_rows for t, _ in box_chunks[1])
    assert store.list_chunk_files(JOB) == sorted(s.relpath for s in stored)
    for s in stored:
        data = store.read_chunk_bytes(JOB, s.relpath)
        assert hashlib.sha256(data).hexdigest() == s.sha256 and len(data) == s.bytes
        _, meta = read_chunk(os.path.join(store.dataset_dir(JOB), s.relpath))
        assert meta.object_id == box_chunks[0].object_id
    t = store.dataset(JOB).to_table()
    assert t.num_rows == rows and set(t.column("object_id").to_pylist()) == {box_chunks[0].object_id}
    assert len(set(t.column("grasp_id").to_pylist())) == rows
    df = pd.read_parquet(store.dataset_dir(JOB))
    assert len(df) == rows
    n = duckdb.sql(
        f"SELECT count(DISTINCT grasp_id) FROM read_parquet('{store.dataset_dir(JOB)}/**/*.parquet', hive_partitioning=true)"
    ).fetchall()[0][0]
    assert n == rows
    # a rerun replaces, never duplicates
    _write_all(store, box_chunks)
    assert store.dataset(JOB).to_table().num_rows == rows
    store.write_manifest(JOB, {"rows": rows})
    assert store.read_manifest(JOB) == {"rows": rows}


def test_paths_are_validated(tmp_path):
    store = ResultsStore(tmp_path / "st")
    for bad in ("../x", "a/b", "", "x" * 65):
        with pytest.raises(ChunkFileError):
            store.dataset_dir(bad)
    with pytest.raises(ChunkFileError):
        store.read_chunk_bytes(JOB, "../../objects/x.ply")
    with pytest.raises(ChunkFileError):
        store.get_object("0" * 16)


def test_attempt_markers_count(tmp_path):
    store = ResultsStore(tmp_path / "st")
    assert [store.mark_attempt(JOB, 3) for _ in range(3)] == [1, 2, 3]
    assert store.mark_attempt(JOB, 4) == 1


def test_redact_uri():
    assert redact_uri("s3://AK:SK@b/p?endpoint_override=h:1&secret_key=x") == "s3://b/p?endpoint_override=h:1"
    assert redact_uri("/tmp/x") == "/tmp/x"


_WRITER = """
import pickle, sys
from graspgrid.io.results_store import ResultsStore
table, meta, uri, job = pickle.load(open(sys.argv[1], "rb"))
ResultsStore(uri).write_chunk_table(job, table, meta)
"""


def _crash_write(tmp_path, uri, table, meta, point):
    import pickle

    blob = tmp_path / f"args-{point}.pkl"
    blob.write_bytes(pickle.dumps((table, meta, uri, JOB)))
    env = {**os.environ, "GRASPGRID_FAULT_POINT": point, "GRASPGRID_FAULT_CHUNK": str(meta.chunk)}
    r = subprocess.run([sys.executable, "-c", _WRITER, str(blob)], env=env, cwd=PROJECT_ROOT, timeout=120)
    return r.returncode


def _check_faults(tmp_path, uri, box_chunks):
    """A writer killed at each fault point leaves no torn file and, after a rerun, exactly one good file."""
    store = ResultsStore(uri)
    (table, meta), (table2, meta2) = box_chunks[1][0], box_chunks[1][1]
    good = store.write_chunk_table(JOB, table2, meta2)  # an unrelated committed chunk stays intact
    for point in FAULT_POINTS:
        assert _crash_write(tmp_path, uri, table, meta, point) == FAULT_EXIT_CODE, point
        files = store.list_chunk_files(JOB)
        if point == "after_rename":
            assert len(files) == 2  # the file is complete; the ledger just never heard of it
        else:
            assert files == [good.relpath], (point, files)  # nothing visible, in particular no torn file
        for rel in files:  # every visible file is a complete, readable chunk
            pq.read_table(store.fs.open_input_file(store.dataset_dir(JOB) + "/" + rel))
        again = store.write_chunk_table(JOB, table, meta)
        assert sorted(store.list_chunk_files(JOB)) == sorted([good.relpath, again.relpath])
        assert hashlib.sha256(store.read_chunk_bytes(JOB, again.relpath)).hexdigest() == again.sha256
        assert store.dataset(JOB).to_table().num_rows == table.num_rows + table2.num_rows
        store.fs.delete_file(store.dataset_dir(JOB) + "/" + again.relpath)
    return store


def test_faults_local(tmp_path, box_chunks):
    store = _check_faults(tmp_path, str(tmp_path / "st"), box_chunks)
    assert store.sweep_temporaries(JOB) >= 1  # the mid-write crash left a hidden temporary
    assert store.sweep_temporaries(JOB) == 0


@pytest.fixture(scope="module")
def moto(tmp_path_factory):
    m = MotoServer(tmp_path_factory.mktemp("moto"))
    yield m
    m.stop()


def test_s3_roundtrip(moto, tmp_path, box_chunks):
    moto.make_bucket("gg-rt")
    store = ResultsStore(moto.uri("gg-rt"))
    assert not store.is_local and "testing" not in store.display_uri
    stored = _write_all(store, box_chunks)
    rows = sum(t.num_rows for t, _ in box_chunks[1])
    assert store.list_chunk_files(JOB) == sorted(s.relpath for s in stored)
    t = store.dataset(JOB).to_table()
    assert t.num_rows == rows and len(set(t.column("grasp_id").to_pylist())) == rows
    assert duckdb.sql("SELECT count(*) FROM t").fetchall()[0][0] == rows
    assert len(pd.read_parquet(store.dataset_dir(JOB), filesystem=store.fs)) == rows
    for s in stored:
        assert hashlib.sha256(store.read_chunk_bytes(JOB, s.relpath)).hexdigest() == s.sha256
    store.put_object("00aa", b"ply")
    assert store.has_object("00aa") and store.get_object("00aa") == b"ply"
    store.write_manifest(JOB, {"rows": rows})
    assert store.read_manifest(JOB)["rows"] == rows


def test_faults_s3(moto, tmp_path, box_chunks):
    moto.make_bucket("gg-faults")
    _check_faults(tmp_path, moto.uri("gg-faults"), box_chunks)


def test_local_uri_is_absolute(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert ResultsStore("rel").uri == str(tmp_path / "rel")  # workers run elsewhere: never ship a relative path


def test_chunk_manifest_round_trip():
    stored = StoredChunk("object_id=a/grid_hash=b/chunk-00000003.parquet", "ab" * 32, 1234)
    m = ChunkManifest.of(3, stored, rows=5, poses=40, counts={"feasible": 5, "empty": 30, "collision": 5}, attempt=2, pid=7, seconds=0.25)
    d = m.to_dict()
    assert d == {
        "chunk": 3,
        "relpath": stored.relpath,
        "sha256": stored.sha256,
        "bytes": 1234,
        "rows": 5,
        "poses": 40,
        "counts": {"feasible": 5, "empty": 30, "collision": 5},
        "attempt": 2,
        "pid": 7,
        "seconds": 0.25,
    }
    assert ChunkManifest.from_dict(d) == m and ChunkManifest.from_dict(d).to_dict() == d
    assert list(m.published()) == list(ChunkManifest.PUBLISHED)  # manifest.json's entry: no timings, no pid
    with pytest.raises(KeyError, match="sha256"):
        ChunkManifest.from_dict({k: v for k, v in d.items() if k != "sha256"})
