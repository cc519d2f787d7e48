"""The in-process sampler evaluation: curves, monotonicity, plot."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from graspgrid.errors import SpecError
from graspgrid.scoring.evaluation import evaluate_sampler, log_checkpoints, plot_curves
from graspgrid.scoring.evaluation_spec import EvaluationSpec, RobustSpec


def test_log_checkpoints():
    assert log_checkpoints(1000, count=4) == [10, 46, 215, 1000]
    assert log_checkpoints(5) == [5]
    assert log_checkpoints(0) == []


@pytest.fixture(scope="module")
def box_reference(tmp_path_factory):
    from graspgrid.geometry.grid import GridSpec
    from graspgrid.objects.catalog import resolve_object
    from graspgrid.pipeline import ChunkProcessor
    from graspgrid.scoring.reference import load_reference

    obj = resolve_object("builtin:box")
    out = tmp_path_factory.mktemp("ref")
    proc = ChunkProcessor(obj, GridSpec(step=0.02, so3_level=0, chunk_size=4096))
    for k in range(proc.plan.num_chunks):
        proc.process(k, out)
    return obj, load_reference(out)


def test_evaluate_sampler_curves(box_reference, tmp_path):
    obj, ref = box_reference
    spec = EvaluationSpec(
        sampler="antipodal",
        params={"alpha": np.pi / 6},
        n=300,
        seed=1,
        chunk_samples=100,
        eps=(0.2, 0.6),
        robust=RobustSpec(eps=0.7, gamma=0.05),
        missed_k=5,
    )
    ev = evaluate_sampler(obj, ref, spec)
    assert ev.checkpoints[-1] == 300 and len(ev.positions) == 300
    for curve in ev.coverage.values():
        assert np.all(np.diff(curve) >= 0) and 0 <= curve[0] <= curve[-1] <= 1
    assert ev.coverage["0.6"][-1] >= ev.coverage["0.2"][-1]
    assert np.all(np.diff(ev.cpu_seconds) >= 0) and ev.cpu_seconds[-1] > 0
    assert ev.robust_set_size is not None and ev.precision is None  # a feasible-only reference: not simulated
    assert ev.params == {"alpha": np.pi / 6, "s_min": 0.0, "qmc": "none"}  # canonical on the object
    assert ev.spec_hash == replace(spec.with_canonical_params(obj), simulate=False).content_hash()
    assert len(ev.missed) == 5 and ev.missed[0]["distance"] >= ev.missed[-1]["distance"]
    # the paper's cov2 / cov3 of the final set, from the exact distances (against R and the robust set)
    from graspgrid.scoring.metrics import OMEGA_PAPER, rho_matrix

    d = rho_matrix(ref.positions, ref.quats, ev.positions, ev.quats).min(axis=1)
    assert ev.omega == OMEGA_PAPER and ev.cov2 == pytest.approx(np.exp(-d.max()), rel=1e-9)
    assert ev.cov3 == pytest.approx(np.exp(-d.mean()), rel=1e-9) and ev.missed[0]["distance"] == pytest.approx(d.max())
    assert 0 <= ev.robust_cov2 <= ev.robust_cov3 <= 1
    assert {"cov2", "cov3", "robust_cov2", "robust_cov3", "omega"} <= set(ev.to_dict())
    json.dumps(ev.to_dict())
    png = tmp_path / "fig4.png"
    plot_curves([ev], png, title="box")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_evaluation_uses_its_specs_gripper(box_reference, monkeypatch):
    """A spec naming a gripper other than the reference's is refused before any sample is drawn."""
    from tests.graspgrid.test_evaluation_spec import second_gripper

    obj, ref = box_reference
    name = second_gripper(monkeypatch)
    spec = EvaluationSpec(sampler="uniform", n=10, gripper=name)
    with pytest.raises(SpecError, match=f"gripper: the evaluation names '{name}'"):
        evaluate_sampler(obj, ref, spec)
