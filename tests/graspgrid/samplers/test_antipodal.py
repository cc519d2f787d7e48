"""antipodal(α, s_min): contacts on the surface, closing axis within α of the normal, pads centred."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from graspgrid.errors import SpecError
from graspgrid.geometry.transforms import quat_to_matrix
from graspgrid.samplers import make_sampler

from .conftest import box_distance_to_surface


@pytest.mark.parametrize("alpha", [np.pi / 6, np.pi / 2])
def test_contacts_on_surface_and_axis_in_cone(box, panda, alpha):
    s = make_sampler("antipodal", box, panda, seed=4, params={"alpha": alpha, "s_min": 0})
    f = s.sample_frames(3000)
    assert len(f["p1"]) > 2900  # rays from a closed box always hit the far side
    assert box_distance_to_surface(f["p1"]).max() < 1e-9
    assert box_distance_to_surface(f["p2"]).max() < 1e-7
    assert np.linalg.norm(f["p2"] - f["p1"], axis=1).min() > 1e-6  # near an edge the far hit can be close
    p, q, _ = make_sampler("antipodal", box, panda, seed=4, params={"alpha": alpha, "s_min": 0}).candidates(3000)
    R = quat_to_matrix(q)
    # the same seed again: the frames behind the output poses
    f2 = make_sampler("antipodal", box, panda, seed=4, params={"alpha": alpha, "s_min": 0}).sample_frames(3000)
    x2 = f2["R"][:, :, 0]
    ang = np.arccos(np.clip((x2 * -f2["n"]).sum(1), -1, 1))  # closing axis within alpha of the inward normal
    assert ang.max() <= alpha + 1e-7
    np.testing.assert_allclose(quat_to_matrix(q), f2["R"], atol=1e-9)  # same seed -> same frames
    tcp = p + panda.tcp_z * R[:, :, 2]
    np.testing.assert_allclose(tcp, 0.5 * (f2["p1"] + f2["p2"]), atol=1e-9)  # s_min = 0: pads centred
    # both contacts lie on the closing axis through the TCP
    for c in (f2["p1"], f2["p2"]):
        v = c - tcp
        np.testing.assert_allclose(v - (v * x2).sum(1)[:, None] * x2, 0, atol=1e-9)


def test_farthest_intersection_is_taken(panda):
    import trimesh

    from graspgrid.objects.mesh import load_object

    # two separated slabs: a ray through both must take the far wall of the second slab
    a = trimesh.creation.box(extents=(0.01, 0.05, 0.05))
    b = a.copy()
    a.apply_translation((-0.02, 0, 0))
    b.apply_translation((0.02, 0, 0))
    mesh = trimesh.util.concatenate([a, b])
    obj = load_object(trimesh.exchange.ply.export_ply(mesh, encoding="binary"), file_type="ply", name="slabs")
    s = make_sampler("antipodal", obj, panda, seed=0, params={"alpha": 0})
    w = s.farthest_hits(np.array([[-0.025, 0, 0]]), np.array([[1.0, 0, 0]]))
    assert w[0] == pytest.approx(0.05, abs=1e-9)


def test_standoff_and_roll(box, panda):
    s = make_sampler("antipodal", box, panda, seed=5, params={"alpha": 0.3, "s_min": -0.02})
    f = s.sample_frames(4000)
    assert f["s"].min() >= -0.02 and f["s"].max() <= 0
    assert stats.kstest(f["s"] / -0.02, "uniform").pvalue > 1e-3
    tcp = f["t"] + panda.tcp_z * f["a"]
    np.testing.assert_allclose(tcp - 0.5 * (f["p1"] + f["p2"]), f["s"][:, None] * f["a"], atol=1e-12)
    assert stats.kstest(f["roll"] / (2 * np.pi), "uniform").pvalue > 1e-3
    np.testing.assert_allclose((f["a"] * f["r"]).sum(1), 0, atol=1e-12)  # approach perpendicular to the ray


def test_bad_parameters(box, panda):
    with pytest.raises(SpecError, match="alpha"):
        make_sampler("antipodal", box, panda, params={"alpha": 2.0})
    with pytest.raises(SpecError, match="s_min"):
        make_sampler("antipodal", box, panda, params={"s_min": 0.01})
