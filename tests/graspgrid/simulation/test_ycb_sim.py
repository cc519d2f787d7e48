"""Simulation of real YCB objects (slow: CoACD on a 16k-face mesh takes tens of seconds uncached)."""

import numpy as np
import pytest

from graspgrid.filtering.exact import FeasibilityFilter, Outcome
from graspgrid.geometry.grid import GridPlan, GridSpec
from graspgrid.geometry.transforms import poses_to_matrices
from graspgrid.simulation import GraspSimulator, SimulationSpec

pytestmark = [pytest.mark.slow, pytest.mark.ycb]


def _feasible(obj, n, seed=0):
    grid = GridSpec()
    plan = GridPlan.build(obj.bounds, grid)
    filt = FeasibilityFilter(obj, grid.gripper_description())
    rng = np.random.default_rng(seed)
    ids = rng.permutation(np.unique(rng.integers(0, plan.total, size=60_000)))  # ids are orientation-major
    _, pos, quat = plan.poses(ids)
    keep = filt.classify(pos, quat) == Outcome.FEASIBLE
    return poses_to_matrices(pos[keep], quat[keep])[:n]


@pytest.mark.parametrize("name", ["025_mug", "004_sugar_box", "037_scissors", "011_banana"])
def test_ycb_grid_grasps_simulate_stably(ycb_object, name):
    obj = ycb_object(name)
    T = _feasible(obj, 120)
    assert len(T) >= 100
    with GraspSimulator(obj, SimulationSpec(), nthread=2) as sim:
        r = sim.simulate(T)
        assert len(sim.gm.decomposition) >= 1
    assert r.unstable <= 0.02 * len(T)
    # some grid grasps hold, most feasible ones do not (they nick the object)
    assert 0.01 <= r.succeeded / len(T) <= 0.8
    held = r.object_in_gripper
    # held grasps stop on material (the scissors' blades are ~1 mm thin: a few close almost fully)
    assert np.mean(r.final_opening[held] > 0.001) >= 0.8
    # lost objects moved centimetres relative to the hand (most while closing: their episode ends
    # there, with no shaking record; medians 2.5-4.5 cm)
    lost = ~held & (r.status == "ok")
    assert np.median(r.closing_linear[lost] + np.nan_to_num(r.shaking_linear[lost])) > 0.01
