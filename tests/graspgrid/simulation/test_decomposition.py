import numpy as np
import trimesh

from graspgrid.simulation.decomposition import decompose, default_cache_dir
from graspgrid.simulation.spec import DecompositionSpec


def test_convex_object_is_its_own_hull(box, tmp_path):
    d = decompose(box.mesh, cache_dir=tmp_path)
    assert d.method == "convex" and len(d) == 1 and not d.cached
    v, f = d.hulls[0]
    assert np.allclose(trimesh.Trimesh(v, f).volume, box.mesh.volume)


def test_concave_cup_is_decomposed_and_cached(cup, sim_cache):
    d1 = decompose(cup.mesh, cache_dir=sim_cache)
    assert d1.method == "coacd" and len(d1) > 4
    # the pieces cover the solid but not the cavity: total volume near the cup's, far below its hull's
    vol = sum(trimesh.Trimesh(v, f).volume for v, f in d1.hulls)
    assert vol < 0.6 * cup.mesh.convex_hull.volume
    assert 0.8 * cup.mesh.volume < vol < 1.6 * cup.mesh.volume
    d2 = decompose(cup.mesh, cache_dir=sim_cache)
    assert d2.cached and d2.key == d1.key and len(d2) == len(d1)
    for (va, fa), (vb, fb) in zip(d1.hulls, d2.hulls):
        assert np.array_equal(va, vb) and np.array_equal(fa, fb)


def test_cache_key_covers_settings(box, tmp_path):
    a = decompose(box.mesh, DecompositionSpec(), cache_dir=tmp_path)
    b = decompose(box.mesh, DecompositionSpec(threshold=0.2), cache_dir=tmp_path)
    assert a.key != b.key
    assert len(list(tmp_path.glob("*.npz"))) == 2


def test_cache_dir_from_environment(monkeypatch, tmp_path, box):
    monkeypatch.setenv("GRASPGRID_CACHE_DIR", str(tmp_path))
    assert default_cache_dir() == tmp_path / "coacd"
    decompose(box.mesh)
    assert len(list((tmp_path / "coacd").glob("*.npz"))) == 1


def test_corrupt_cache_file_is_recomputed(box, tmp_path):
    d = decompose(box.mesh, cache_dir=tmp_path)
    (tmp_path / f"{d.key}.npz").write_bytes(b"garbage")
    again = decompose(box.mesh, cache_dir=tmp_path)
    assert not again.cached and len(again) == 1
