"""The chunk worker: per-process processor cache, manifest, errors, and the Ray task on the cluster."""

from __future__ import annotations

import hashlib
import importlib.util

import pyarrow.parquet as pq
import pytest
import ray

from graspgrid.errors import ChunkFileError, DeterministicError
from graspgrid.geometry.grid import GridSpec
from graspgrid.io.results_store import ResultsStore
from graspgrid.job_spec import GridJobSpec
from graspgrid.objects.catalog import resolve_object
from scheduler.jobs import register_object
from scheduler.ledger import Ledger
from tests.ray_helpers import TINY
from workers import chunk_task
from workers.chunk_task import process_chunk, run_chunk

JOB = "feedfacefeedfacefeedfacefeedface"


@pytest.fixture
def store(tmp_path):
    st = ResultsStore(tmp_path / "store")
    register_object(Ledger(":memory:"), st, resolve_object("builtin:box"))
    return st


def _spec(object_id: str, grid: dict, simulation: dict | None) -> dict:
    """A stored grid job spec (what the ledger holds; run_chunk also takes the typed GridJobSpec)."""
    return {"object_id": object_id, "grid": grid, "simulation": simulation, "include_rejected": False}


@pytest.fixture(scope="module")
def box():
    return resolve_object("builtin:box")


def test_run_chunk_writes_and_caches(store, box):
    grid = GridSpec(**TINY).to_dict()
    chunk_task.PROCESSORS.clear()  # other tests in this process may have warmed it
    builds = chunk_task.PROCESSORS.builds
    a = run_chunk(store.uri, JOB, _spec(box.object_id, grid, None), 0)
    b = run_chunk(store.uri, JOB, _spec(box.object_id, grid, None), 1)
    assert chunk_task.PROCESSORS.builds == builds + 1  # one processor for both chunks
    for m in (a, b):
        data = store.read_chunk_bytes(JOB, m["relpath"])
        assert hashlib.sha256(data).hexdigest() == m["sha256"] and len(data) == m["bytes"]
        assert m["rows"] == m["counts"]["feasible"] and m["poses"] == 256 and m["attempt"] == 1
        assert m["simulated"] == 0
    t = pq.read_table(store.dataset_dir(JOB) + "/" + a["relpath"])
    assert t.num_rows == a["rows"]
    assert set(a) >= {"chunk", "relpath", "sha256", "bytes", "rows", "poses", "counts", "attempt", "seconds"}
    again = run_chunk(store.uri, JOB, _spec(box.object_id, grid, None), 0)
    assert again["attempt"] == 2 and again["sha256"] == a["sha256"]  # deterministic bytes, replaced in place
    assert len(store.list_chunk_files(JOB)) == 2


@pytest.mark.ycb
def test_run_chunk_on_a_ycb_object(tmp_path, ycb_object):
    """The worker path (store -> reload by id -> filter) on a real scanned mesh, not only the box."""
    mug = ycb_object("025_mug")
    st = ResultsStore(tmp_path / "store")
    register_object(Ledger(":memory:"), st, mug)
    m = run_chunk(st.uri, JOB, _spec(mug.object_id, GridSpec(step=0.02, so3_level=0, chunk_size=4096).to_dict(), None), 0)
    assert m["poses"] == 4096 and m["rows"] == m["counts"]["feasible"] > 0


def test_unknown_object_is_deterministic(store):
    with pytest.raises(ChunkFileError):
        run_chunk(store.uri, JOB, _spec("0123456789abcdef", GridSpec(**TINY).to_dict(), None), 0)


def test_simulation_without_module_or_bad_spec_is_a_spec_error(store, box):
    with pytest.raises(DeterministicError):
        run_chunk(store.uri, JOB, _spec(box.object_id, GridSpec(**TINY).to_dict(), {"no_such_field": 1}), 0)


@pytest.mark.cluster
def test_ray_task_on_both_nodes(ray_cluster, store, box):
    grid = GridSpec(**TINY).to_dict()
    spec = GridJobSpec.from_dict(_spec(box.object_id, grid, None))  # the typed spec, pickled whole to the task
    refs = [process_chunk.options(max_retries=1).remote(store.uri, JOB, spec, k) for k in range(8)]
    ms = ray.get(refs, timeout=120)
    assert [m["chunk"] for m in ms] == list(range(8))
    assert len(store.list_chunk_files(JOB)) == 8
    assert all(len(repr(m)) < 2000 for m in ms)  # a small manifest, not pose data


@pytest.mark.cluster
def test_deterministic_error_reaches_the_driver_typed(ray_cluster, store):
    ref = process_chunk.options(max_retries=2, retry_exceptions=[]).remote(
        store.uri, JOB, _spec("0123456789abcdef", GridSpec(**TINY).to_dict(), None), 0
    )
    with pytest.raises(ray.exceptions.RayTaskError) as e:
        ray.get(ref, timeout=120)
    assert isinstance(e.value.cause, ChunkFileError)


@pytest.mark.skipif(importlib.util.find_spec("graspgrid.simulation") is None, reason="graspgrid.simulation not built yet")
def test_simulation_spec_passes_through(store, box):
    from graspgrid.simulation.spec import SimulationSpec

    grid = GridSpec(step=0.02, so3_level=0, chunk_size=2048).to_dict()
    m = run_chunk(store.uri, JOB, _spec(box.object_id, grid, SimulationSpec().to_dict()), 3)
    assert m["rows"] > 0 and m["simulated"] == m["rows"]
    t = pq.read_table(store.dataset_dir(JOB) + "/" + m["relpath"])
    assert t.column("sim_status").null_count == 0
