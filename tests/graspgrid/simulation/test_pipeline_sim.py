"""ChunkProcessor's optional simulation step and filling the simulation columns of filter-only chunk files."""

import pyarrow.parquet as pq
import pytest

from graspgrid.geometry.grid import GridSpec
from graspgrid.io.chunkio import SIM_COLUMNS, read_chunk
from graspgrid.pipeline import ChunkProcessor, file_sha256, simulate_chunk_file
from graspgrid.simulation.rollout import GraspSimulator
from graspgrid.simulation.spec import SimulationSpec

GRID = GridSpec(step=0.02, so3_level=0, chunk_size=500)


@pytest.fixture(scope="module")
def sim_proc(box, sim_cache):
    p = ChunkProcessor(box, GRID, sim_spec=SimulationSpec(), sim_threads=2, sim_cache_dir=sim_cache)
    yield p
    p.close()


def test_simulated_chunk_has_filled_columns_and_spec(sim_proc, tmp_path):
    s = sim_proc.process(0, tmp_path)
    table, meta = read_chunk(s.path)
    assert s.rows == s.counts["feasible"] == s.simulated == table.num_rows > 0
    assert meta.simulation_spec == SimulationSpec().to_dict()
    assert s.sim_hash == SimulationSpec().content_hash()
    cols = table.to_pydict()
    assert set(cols["sim_status"]) <= {"ok", "unstable"}
    assert sum(cols["object_in_gripper"]) == s.succeeded
    assert s.unstable == cols["sim_status"].count("unstable")
    ok = [i for i, st in enumerate(cols["sim_status"]) if st == "ok"]
    # null for ok rows by definition: the unstable reason; the shaking motion of objects lost while closing
    maybe_null = {"sim_unstable_reason", "object_motion_during_shaking_linear", "object_motion_during_shaking_angular"}
    for c in SIM_COLUMNS:
        assert all(cols[c][i] is not None for i in ok) or c in maybe_null
    assert all(cols["sim_unstable_reason"][i] is None for i in ok)
    assert all((cols["object_motion_during_shaking_linear"][i] is None) <= (not cols["object_in_gripper"][i]) for i in ok)
    assert s.sim_seconds > 0
    assert 0 <= s.succeeded <= s.simulated


def test_simulated_chunk_file_is_deterministic(sim_proc, box, sim_cache, tmp_path):
    a = sim_proc.process(1, tmp_path / "a")
    other = ChunkProcessor(box, GRID, sim_spec=SimulationSpec(), sim_threads=1, sim_batch_size=5, sim_cache_dir=sim_cache)
    b = other.process(1, tmp_path / "b")
    other.close()
    again = sim_proc.process(1, tmp_path / "a")
    assert a.sha256 == b.sha256 == again.sha256 == file_sha256(again.path)


def test_filter_only_processor_is_unchanged(box, tmp_path):
    s = ChunkProcessor(box, GRID).process(0, tmp_path)
    table, meta = read_chunk(s.path)
    assert meta.simulation_spec is None and s.simulated == 0 and s.sim_hash is None
    assert table.column("sim_status").null_count == table.num_rows


def test_fill_filter_written_chunk_equals_direct_simulation(sim_proc, box, sim_cache, tmp_path):
    direct = sim_proc.process(2, tmp_path / "direct")
    filt = ChunkProcessor(box, GRID).process(2, tmp_path / "filled")
    with GraspSimulator(box, SimulationSpec(), cache_dir=sim_cache) as sim:
        f = simulate_chunk_file(filt.path, box, sim)
    assert f.simulated == direct.simulated and f.succeeded == direct.succeeded
    assert pq.read_table(f.path).equals(pq.read_table(direct.path))
    assert read_chunk(f.path)[1] == read_chunk(direct.path)[1]
    assert f.sha256 == direct.sha256


def test_include_rejected_simulates_only_feasible_rows(box, sim_cache, tmp_path):
    p = ChunkProcessor(box, GRID, include_rejected=True, sim_spec=SimulationSpec(), sim_cache_dir=sim_cache)
    s = p.process(3, tmp_path)
    p.close()
    cols = read_chunk(s.path)[0].to_pydict()
    for outcome, status in zip(cols["outcome"], cols["sim_status"]):
        assert (status is not None) == (outcome == "feasible")
    assert s.simulated == s.counts["feasible"] < s.rows


def test_fill_rejects_a_chunk_of_another_object(box, cup, sim_cache, tmp_path):
    from graspgrid.errors import ChunkFileError

    s = ChunkProcessor(box, GRID).process(0, tmp_path)
    with GraspSimulator(box, SimulationSpec(), cache_dir=sim_cache) as sim, pytest.raises(ChunkFileError):
        simulate_chunk_file(s.path, cup, sim)
