"""The planner against real runs: its estimates of a job's feasible and held poses come from a sample of the
grid filtered and simulated for real, and must bracket what the whole job finds."""

from __future__ import annotations

import numpy as np
import pytest

from graspgrid.errors import SpecError
from graspgrid.job_spec import GridJobSpec
from graspgrid.objects.catalog import resolve_object
from graspgrid.pipeline import ChunkProcessor
from graspgrid.planner import BLOCK, estimate_job, ratio_total


@pytest.fixture(scope="module")
def box():
    return resolve_object("builtin:box")


def _real_run(obj, spec: GridJobSpec, tmp_path) -> dict:
    """Every chunk of the job, filtered (and simulated) in this process: the counts the planner estimates."""
    proc = ChunkProcessor(obj, spec.grid, sim_spec=spec.simulation)
    try:
        feasible = held = 0
        for k in range(proc.plan.num_chunks):
            s = proc.process(k, tmp_path)
            feasible += s.counts["feasible"]
            held += s.succeeded
    finally:
        proc.close()
    return {"poses": proc.plan.total, "chunks": proc.plan.num_chunks, "feasible": feasible, "held": held}


def test_the_ratio_interval_covers_the_truth_about_95_percent_of_the_time():
    rng = np.random.default_rng(7)
    blocks = 400
    x = np.full(blocks, BLOCK)
    y = rng.binomial(BLOCK, rng.beta(0.5, 4.0, blocks))  # clustered: blocks differ a lot, as orientations do
    truth, covered = y.sum(), 0
    for _ in range(300):
        s = rng.choice(blocks, 25, replace=False)
        iv = ratio_total(x[s], y[s], blocks, int(x.sum()))
        covered += iv.lo <= truth <= iv.hi
    assert 0.88 <= covered / 300 <= 0.99, covered
    whole = ratio_total(x, y, blocks, int(x.sum()))
    assert whole.value == whole.lo == whole.hi == truth  # the whole grid: exact


def test_filter_only_plan_of_the_default_grid_matches_the_real_run(box, tmp_path):
    spec = GridJobSpec.from_request(box.object_id, step=0.02, so3_level=1, chunk_size=4096, simulation=None)
    est = estimate_job(box, spec, budget_s=600, max_blocks=24)
    real = _real_run(box, spec, tmp_path)
    assert (est["poses"], est["chunks"]) == (real["poses"], real["chunks"])  # exact
    f = est["feasible"]
    print(f"\nfeasible: estimated {f['estimate']:.0f} [{f['lo95']:.0f}, {f['hi95']:.0f}], real {real['feasible']}")
    assert abs(f["estimate"] - real["feasible"]) <= 0.2 * real["feasible"]
    assert f["lo95"] <= real["feasible"] <= f["hi95"]
    assert est["sample"]["blocks"] == 24 and "held" not in est and "simulation" not in est["cpu_seconds"]
    assert est["cpu_seconds"]["filter"] > 0 and est["result_bytes"] > 0 and set(est["wall_s"]) == {"1", "2", "16", "256"}


@pytest.mark.slow  # in `make test-slow` (CI runs it): keeps `make test` near 5 min on 2 cores
def test_simulated_plan_brackets_the_real_runs_held_grasps(box, tmp_path):
    spec = GridJobSpec.from_request(box.object_id, step=0.04, so3_level=1, chunk_size=4096, simulation={})
    est = estimate_job(box, spec, budget_s=600, max_blocks=10)
    real = _real_run(box, spec, tmp_path)
    f, h = est["feasible"], est["held"]
    print(
        f"\nheld: estimated {h['estimate']:.0f} [{h['lo95']:.0f}, {h['hi95']:.0f}], real {real['held']}; feasible real {real['feasible']}"
    )
    assert f["lo95"] <= real["feasible"] <= f["hi95"] and h["lo95"] <= real["held"] <= h["hi95"]
    assert est["sample"]["simulated"] == est["sample"]["feasible"] > 0  # every sampled feasible pose was simulated
    assert est["cpu_seconds"]["simulation"] > 0 and est["rates"]["grasps_per_cpu_s"] > 0


@pytest.mark.slow
def test_default_job_plan_is_within_20_percent_of_the_real_run(box, tmp_path):
    """The issue's statement: the built-in box at 2 cm / L = 1 (14,064 feasible) with a ~30 s budget."""
    spec = GridJobSpec.from_request(box.object_id, step=0.02, so3_level=1, chunk_size=4096, simulation={})
    est = estimate_job(box, spec, budget_s=30)
    real = _real_run(box, spec, tmp_path)
    print(f"\nplan {est['feasible']} / {est['held']}; real {real}")
    assert abs(est["feasible"]["estimate"] - real["feasible"]) <= 0.2 * real["feasible"]
    assert est["held"]["lo95"] <= real["held"] <= est["held"]["hi95"]


@pytest.mark.parametrize(
    "kw,field", [({"budget_s": 0}, "budget_s"), ({"budget_s": -1}, "budget_s"), ({"cores": (0,)}, "cores"), ({"cores": (10**9,)}, "cores")]
)
def test_bad_budget_or_cores_is_refused_naming_the_field(box, kw, field):
    spec = GridJobSpec.from_request(box.object_id, step=0.02, so3_level=1, simulation=None)
    with pytest.raises(SpecError, match=field):
        estimate_job(box, spec, **kw)
