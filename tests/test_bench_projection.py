"""bench/projection.py's estimator on a tiny built-in box job whose chunks ran through the real worker function.

Every chunk of the box at 2 cm / L = 0 (512-id chunks) runs through :func:`workers.chunk_task.run_chunk` (the code a
Ray worker runs, here in-process) into a real results store, so the manifests carry real counts and timings. The
projection from all chunks is the exact total with an interval of zero width; from a seeded sample, its interval
holds the true total; the planner on the whole grid agrees with it; wall times follow the stated model.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

import projection

from graspgrid.geometry.grid import GridPlan, GridSpec
from graspgrid.io.results_store import ResultsStore
from graspgrid.job_spec import GridJobSpec
from graspgrid.objects.catalog import resolve_object
from graspgrid.planner import Interval, estimate_job
from graspgrid.simulation.spec import SimulationSpec
from workers.chunk_task import run_chunk

GRID = dict(step=0.02, so3_level=0, chunk_size=512)  # the box: 30 chunks


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    box = resolve_object("builtin:box")
    store = ResultsStore(tmp_path_factory.mktemp("store"))
    store.put_object(box.object_id, box.to_ply_bytes())
    spec = GridJobSpec(box.object_id, GridSpec(**GRID))
    plan = GridPlan.build(box.bounds, spec.grid)
    chunks = [run_chunk(store.uri, "filterjob", spec, k) for k in range(plan.num_chunks)]
    return box, spec, plan, store, chunks


def test_sample_chunks_is_seeded_distinct_and_sized():
    a = projection.sample_chunks(8095, 0.005, seed=0)
    assert a == projection.sample_chunks(8095, 0.005, seed=0) != projection.sample_chunks(8095, 0.005, seed=1)
    assert len(a) == len(set(a)) == 41 and a == sorted(a) and a[0] >= 0 and a[-1] < 8095
    assert len(projection.sample_chunks(10, 0.01, seed=0, minimum=3)) == 3
    with pytest.raises(ValueError, match="fraction"):
        projection.sample_chunks(10, 0.0, seed=0)


@pytest.mark.slow  # ~12 CPU-s for the module: the box's filter, simulator and planner builds, 33 chunk files
def test_all_chunks_give_the_exact_totals(job):
    _, _, plan, _, chunks = job
    p = projection.project(chunks, plan.num_chunks, plan.total)
    feasible = sum(c["counts"]["feasible"] for c in chunks)
    assert feasible > 0 and p["feasible"].value == pytest.approx(feasible)
    assert p["feasible"].lo == p["feasible"].hi == p["feasible"].value  # the whole population: no sampling error
    assert p["result_bytes"].value == pytest.approx(sum(c["bytes"] for c in chunks))
    cpu = p["cpu_seconds"]
    assert cpu["total"].value == pytest.approx(sum(c["compute_cpu_seconds"] for c in chunks))
    assert cpu["filter"].value + cpu["simulation"].value + cpu["write"].value == pytest.approx(cpu["total"].value)
    assert cpu["simulation"].value < 0.01 * cpu["total"].value and p["held"].value == 0.0  # a filter-only job


@pytest.mark.slow  # ~12 CPU-s for the module: the box's filter, simulator and planner builds, 33 chunk files
def test_a_sample_interval_holds_the_truth_and_the_planner_agrees(job):
    box, spec, plan, _, chunks = job
    truth = sum(c["counts"]["feasible"] for c in chunks)
    ks = projection.sample_chunks(plan.num_chunks, 0.25, seed=3)
    p = projection.project([chunks[k] for k in ks], plan.num_chunks, plan.total)
    assert p["feasible"].lo < p["feasible"].value < p["feasible"].hi and p["feasible"].lo <= truth <= p["feasible"].hi
    whole = projection.project(chunks, plan.num_chunks, plan.total)
    planned = estimate_job(box, spec, budget_s=120, seed=0, cores=(1, 16))  # a grid this small is sampled whole
    assert planned["sample"]["poses"] == plan.total
    r = projection.compare(whole, planned)
    assert r["feasible"] == 1.0 and 0.75 <= r["result_bytes"] <= 1.25
    assert set(r) == {"feasible", "cpu_filter", "result_bytes"}  # no simulation figures for a filter-only plan


def test_wall_times_follow_the_model():
    total, n = Interval(3600.0, 3000.0, 4200.0), 30  # CPU-s of a 30-chunk job
    w = projection.wall_times(total, n, setup_s=2.0, overhead_s=0.01, chunks_per_s=None, cores=(1, 16, 256))
    assert w["1"].value == pytest.approx(2.0 + total.value + n * 0.01)
    assert w["16"].value == pytest.approx(2.0 + math.ceil(n / 16) * (total.value / n + 0.01))
    assert w["256"].value == pytest.approx(2.0 + total.value / n + 0.01)  # more cores than chunks: one chunk each
    assert w["1"].lo < w["1"].value < w["1"].hi and w["1"].value > w["16"].value > w["256"].value
    slow = projection.wall_times(total, n, setup_s=2.0, overhead_s=0.01, chunks_per_s=0.005, cores=(256,))
    assert slow["256"].value == pytest.approx(n / 0.005)  # the controller's rate bounds it


@pytest.mark.slow  # ~12 CPU-s for the module: the box's filter, simulator and planner builds, 33 chunk files
def test_held_and_simulation_cpu_from_simulated_chunks(job, tmp_path):
    box, spec, plan, _, _ = job
    store = ResultsStore(tmp_path / "store")
    store.put_object(box.object_id, box.to_ply_bytes())
    sim = GridJobSpec(box.object_id, spec.grid, SimulationSpec(gripper=spec.grid.gripper, density=box.mass_properties.density))
    ks = projection.sample_chunks(plan.num_chunks, 0.1, seed=0)
    chunks = [run_chunk(store.uri, "simjob", sim, k) for k in ks]
    assert sum(c["simulated"] for c in chunks) == sum(c["counts"]["feasible"] for c in chunks) > 0
    p = projection.project(chunks, plan.num_chunks, plan.total)
    x = np.array([c["poses"] for c in chunks])
    held = np.array([c["sim_succeeded"] for c in chunks])
    assert p["held"].value == pytest.approx(plan.total * held.sum() / x.sum())
    assert p["cpu_seconds"]["simulation"].value > 0 and p["held"].hi <= plan.total


@pytest.mark.slow  # ~12 CPU-s for the module: the box's filter, simulator and planner builds, 33 chunk files
def test_the_pose_sample_of_the_whole_grid_is_exact_and_seeded(job):
    box, spec, plan, _, chunks = job
    truth = sum(c["counts"]["feasible"] for c in chunks)
    sim_spec = GridJobSpec(box.object_id, spec.grid, SimulationSpec())
    a = projection.pose_sample(box, sim_spec, plan, plan.total, 30, seed=0)  # every id: the feasible count is exact
    assert a["poses"] == plan.total and a["feasible"] == truth > 30
    assert a["feasible_total"]["lo95"] == a["feasible_total"]["hi95"] == truth  # the whole grid: no sampling error
    assert a["simulated"] == 30 and 0 <= a["held"] <= 30
    lo, hi = a["held_share_of_feasible"]["lo95"], a["held_share_of_feasible"]["hi95"]
    assert 0 <= lo <= a["held"] / 30 <= hi <= 1 and a["grasps_per_cpu_s"] > 0
    b = projection.pose_sample(box, sim_spec, plan, plan.total // 3, 30, seed=1)  # a third of the ids, another seed
    assert b["poses"] == plan.total // 3 and b["feasible_total"]["lo95"] <= truth <= b["feasible_total"]["hi95"]
    assert b["feasible_total"]["lo95"] < b["feasible_total"]["hi95"]  # a part of it: a real interval
    assert projection.pose_sample(box, sim_spec, plan, plan.total // 3, 30, seed=1)["held"] == b["held"]  # seeded


def test_negative_pose_sample_sizes_are_a_usage_error(capsys):
    with pytest.raises(SystemExit) as e:
        projection.main(["--pose-sample", "-1"])
    assert e.value.code == 2 and "--pose-sample" in capsys.readouterr().err
