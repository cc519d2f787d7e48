"""Physics regression against FleX: 200 grasps of the ACRONYM calibration object (docs/simulation_fidelity.md)."""

from pathlib import Path

import numpy as np
import pytest

from graspgrid.simulation import GraspSimulator, SimulationSpec

SHARED_H5 = (
    Path(__file__).resolve().parents[4] / "shared" / "data" / "acronym" / ("Table_99cf659ae2fe4b87b72437fd995483b_0.009700376721042367.h5")
)
# bench/fidelity.py --n 200 with the default spec measured 0.785 (see the doc); the floor sits just under it.
AGREEMENT_FLOOR = 0.77


@pytest.mark.slow
@pytest.mark.skipif(not SHARED_H5.is_file(), reason=f"the ACRONYM example is not at {SHARED_H5}")
def test_agreement_with_flex_on_200_calibration_grasps(sim_cache):
    from graspgrid.io.acronym import acronym_mesh_path, read_acronym
    from graspgrid.objects.catalog import resolve_object

    rec = read_acronym(SHARED_H5)
    sel = np.sort(np.random.default_rng(0).permutation(len(rec))[:200])  # bench/fidelity.py's --n 200 subset
    spec = SimulationSpec(density=rec.density, friction=rec.friction)
    obj = resolve_object(str(acronym_mesh_path(rec)), scale=rec.scale, density=spec.density)
    with GraspSimulator(obj, spec, cache_dir=sim_cache) as sim:
        res = sim.simulate(rec.transforms[sel])
    assert res.unstable == 0
    agreement = float(np.mean(res.object_in_gripper == rec.success[sel]))
    assert agreement >= AGREEMENT_FLOOR, agreement
