"""The physics does not depend on where the object's mesh origin is.

Moving the mesh and its grasps together (by metres, or rotating both) is the same
physical situation, so it must give the same labels: the object body lives at its
centre of mass, never at the mesh origin.
"""

from pathlib import Path

import numpy as np
import pytest
import trimesh

from graspgrid.geometry.transforms import quat_to_matrix
from graspgrid.objects.catalog import builtin_box
from graspgrid.objects.mesh import load_object
from graspgrid.simulation import GraspSimulator, SimulationSpec

from .conftest import BOX_ACROSS_5CM, TCP_Z, hand_pose, rot_y

SHARED_H5 = (
    Path(__file__).resolve().parents[4] / "shared" / "data" / "acronym" / ("Table_99cf659ae2fe4b87b72437fd995483b_0.009700376721042367.h5")
)


def moved(mesh: trimesh.Trimesh, T: np.ndarray, M: np.ndarray, density=150.0):
    """(object, poses) with the mesh and the (N,4,4) hand poses both moved by the rigid (4,4) transform M."""
    m = mesh.copy()
    m.apply_transform(M)
    obj = load_object(trimesh.exchange.ply.export_ply(m, encoding="binary"), file_type="ply", scale=1.0, density=density)
    return obj, np.einsum("ij,njk->nik", M, T)


def rigid(R=None, t=(0, 0, 0)) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = np.eye(3) if R is None else R, t
    return M


def box_grasps() -> np.ndarray:
    """Held across the 5 cm side, off-centre, tilted; an oblique one that slips; one that misses."""
    return np.stack(
        [
            hand_pose(BOX_ACROSS_5CM, [0, 0, TCP_Z]),
            hand_pose(BOX_ACROSS_5CM, [0, 0.03, TCP_Z + 0.01]),
            hand_pose(rot_y(20) @ BOX_ACROSS_5CM, [0, 0, TCP_Z]),
            hand_pose(rot_y(45) @ BOX_ACROSS_5CM, [0, 0, 0.1376]),
            hand_pose(BOX_ACROSS_5CM, [0, 0, TCP_Z + 0.03]),
        ]
    )


def labels(obj, T, spec, cache):
    with GraspSimulator(obj, spec, cache_dir=cache) as sim:
        return sim.simulate(T)


@pytest.mark.parametrize(
    "M",
    [
        rigid(t=(3.0, -2.0, 5.0)),
        rigid(quat_to_matrix(np.array([0.3, -0.5, 0.7, 0.4]) / np.linalg.norm([0.3, -0.5, 0.7, 0.4])), (-1.5, 0.7, 2.5)),
    ],
    ids=["translated", "rotated_and_translated"],
)
def test_box_labels_do_not_depend_on_the_mesh_frame(M, sim_cache):
    spec = SimulationSpec()
    T = box_grasps()
    base = labels(*moved(builtin_box(), T, np.eye(4)), spec, sim_cache)
    other = labels(*moved(builtin_box(), T, M), spec, sim_cache)
    assert base.unstable == other.unstable == 0
    assert base.object_in_gripper.tolist() == other.object_in_gripper.tolist()
    assert 0 < base.succeeded < len(T)  # both outcomes are exercised
    for attr in ("closing_linear", "shaking_linear", "final_opening"):
        assert np.allclose(getattr(base, attr), getattr(other, attr), atol=2e-4, equal_nan=True), attr


@pytest.mark.slow
@pytest.mark.skipif(not SHARED_H5.is_file(), reason=f"the ACRONYM example is not at {SHARED_H5}")
def test_calibration_object_far_from_its_origin(sim_cache):
    """The ACRONYM table's mesh lies 2.7 m from its origin: no grasp is unstable and moving it to the origin changes nothing."""
    from graspgrid.io.acronym import acronym_mesh_path, read_acronym
    from graspgrid.objects.catalog import resolve_object

    rec = read_acronym(SHARED_H5)
    obj = resolve_object(str(acronym_mesh_path(rec)), scale=rec.scale)
    assert np.linalg.norm(obj.mass_properties.center_of_mass) > 2.0
    T = rec.transforms[np.random.default_rng(0).permutation(len(rec))[:100]]
    spec = SimulationSpec()
    base = labels(obj, T, spec, sim_cache)
    other = labels(*moved(obj.mesh, T, rigid(t=-np.asarray(obj.mass_properties.center_of_mass))), spec, sim_cache)
    assert base.unstable == other.unstable == 0
    assert np.mean(base.object_in_gripper == other.object_in_gripper) >= 0.98
