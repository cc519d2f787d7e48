"""The triangle certificates of convex parts (graspgrid/filtering/polytope.py) against FCL, pose for pose.

Real FCL, no mocks: every pose a certificate decides must be decided the same way by the
reference filter's own FCL call (hit: contact; clear: no contact), and near the surface the
certificates must decide almost every pose (else the fast filter would gain nothing).
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from graspgrid.filtering.exact import FeasibilityFilter
from graspgrid.filtering.polytope import ConvexBandCertifier
from graspgrid.grippers.builtins import builtin_gripper
from graspgrid.grippers.description import ConvexPart
from graspgrid.objects.mesh import load_object


def _cup():
    """A thin-walled cup (1.5 mm walls), 7 cm across, 9 cm tall."""
    import manifold3d as m3

    outer = m3.Manifold.cylinder(0.09, 0.035, 0.035, 96)
    inner = m3.Manifold.cylinder(0.09, 0.0335, 0.0335, 96).translate((0.0, 0.0, 0.0015))
    mm = (outer - inner).to_mesh()
    mesh = trimesh.Trimesh(mm.vert_properties[:, :3], mm.tri_verts)
    return load_object(trimesh.exchange.ply.export_ply(mesh, encoding="binary"), file_type="ply", name="cup")


def _near_surface_poses(obj, part, n_orient, per, seed):
    """(R, P) per orientation: positions that put the part's centre within a few mm of surface points."""
    rng = np.random.default_rng(seed)
    pts, _ = trimesh.sample.sample_surface(obj.mesh, n_orient * per, seed=seed)
    out = []
    for k, R in enumerate(Rotation.random(n_orient, random_state=seed).as_matrix()):
        # the part's nearest hull vertex to the surface point, plus a small random offset
        v = np.asarray(part.vertices)[rng.integers(len(part.vertices), size=per)]
        P = pts[k * per : (k + 1) * per] - v @ R.T + rng.normal(scale=0.002, size=(per, 3))
        out.append((R, P))
    return out


@pytest.mark.parametrize("gripper", ["franka_panda", "umi_gripper"])
def test_certificates_agree_with_fcl_and_decide_most_near_surface_poses(gripper):
    obj = _cup()
    g = builtin_gripper(gripper)
    ref = FeasibilityFilter(obj, g)
    cert = ConvexBandCertifier(obj.mesh)
    decided = total = hits = clears = 0
    for part, co in zip(g.collision_parts, ref.part_objects):
        assert isinstance(part, ConvexPart)
        for R, P in _near_surface_poses(obj, part, n_orient=2, per=60, seed=3):
            hit, clear = cert.certify(part, R, P)
            assert not np.any(hit & clear)
            centres = P + R @ np.asarray(part.center)
            fcl_contact = np.array([ref.scene.collides(co, R, c) for c in centres])
            assert np.all(fcl_contact[hit]), f"{part.name}: a certified hit without FCL contact"
            assert not np.any(fcl_contact[clear]), f"{part.name}: a certified clear pose with FCL contact"
            decided += int(hit.sum() + clear.sum())
            hits += int(hit.sum())
            clears += int(clear.sum())
            total += len(P)
    assert hits > 0 and clears > 0
    assert decided >= 0.9 * total, (decided, total)


def test_a_part_deep_inside_a_patch_and_far_away():
    """A cube of the object swallowing a small part is a hit; the part far from it is clear."""
    obj = load_object(trimesh.exchange.ply.export_ply(trimesh.creation.box(extents=(0.2, 0.2, 0.2))), file_type="ply", name="block")
    g = builtin_gripper("franka_panda")
    cert = ConvexBandCertifier(obj.mesh)
    finger = g.left_finger
    R = np.eye(3)
    # the finger straddling the block's +x face (hit), and 5 cm off it (clear)
    c = np.asarray(finger.center)
    P = np.array([[0.1 - c[0], -c[1], -c[2]], [0.15 - c[0] + 0.02, -c[1], -c[2]]])
    hit, clear = cert.certify(finger, R, P)
    assert hit.tolist() == [True, False]
    assert clear.tolist() == [False, True]
