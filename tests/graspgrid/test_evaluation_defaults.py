"""Default cov1 radii from the reference's resolution, and sampler parameters shown as written."""

from __future__ import annotations

import json
import math

import pytest

from graspgrid.errors import SpecError
from graspgrid.geometry.grid import GridSpec
from graspgrid.scoring.evaluation import default_eps, evaluate_sampler, plot_curves, reference_resolution, sampler_label
from graspgrid.scoring.evaluation_spec import EvaluationJobSpec, EvaluationSpec
from graspgrid.scoring.metrics import OMEGA_PAPER, to_mm_deg
from scheduler.evaluations import bind_to_reference
from scheduler.ledger_rows import JobRow

COARSE = GridSpec(step=0.02, so3_level=1, chunk_size=4096)


@pytest.fixture(scope="module")
def box_reference(tmp_path_factory):
    """A coarse feasible-only reference of the built-in box (2 cm, L = 0), computed in this process."""
    from graspgrid.objects.catalog import resolve_object
    from graspgrid.pipeline import ChunkProcessor
    from graspgrid.scoring.reference import load_reference

    obj = resolve_object("builtin:box")
    out = tmp_path_factory.mktemp("ref")
    proc = ChunkProcessor(obj, GridSpec(step=0.02, so3_level=0, chunk_size=4096))
    for k in range(proc.plan.num_chunks):
        proc.process(k, out)
    return obj, load_reference(out)


def test_reference_resolution_is_one_lattice_step_plus_half_an_orientation_step():
    # 2 cm under the paper's ω (8.73 rad/m) + (60°/2)/2 = 0.1745 + 0.2618 rad = 50 mm-deg
    r = reference_resolution(0.02, 1, OMEGA_PAPER)
    assert r == pytest.approx(OMEGA_PAPER * 0.02 + math.radians(15.0))
    assert float(to_mm_deg(r, OMEGA_PAPER)) == pytest.approx(50.0)
    eps, source = default_eps(0.02, 1, OMEGA_PAPER)
    assert eps == pytest.approx((r, 2 * r)) and source.startswith("reference resolution (1x, 2x of")
    assert "step 20 mm, so3_level 1" in source


def test_binding_stores_explicit_derived_radii():
    spec = EvaluationSpec(sampler="antipodal", params={"alpha": "pi/6", "s_min": 0}, n=50)
    assert spec.eps is None
    row = JobRow(
        job_id="cd" * 16,
        object_id="ab" * 8,
        spec={"grid": COARSE.to_dict(), "simulation": None},
        grid_hash=COARSE.content_hash(),
        num_chunks=1,
        total_poses=1,
        state="succeeded",
        created_at=0.0,
    )
    job = bind_to_reference(row, spec)
    want, source = default_eps(COARSE.step, COARSE.so3_level, spec.omega)
    assert job.evaluation.eps == want and job.evaluation.eps_source == source
    stored = json.loads(json.dumps(job.to_dict()))
    assert stored["evaluation"]["eps"] == list(want) and stored["evaluation"]["eps_source"] == source
    back = EvaluationJobSpec.from_dict(stored)
    assert back == job and back.content_hash() == job.content_hash()
    # the display fields do not name the evaluation: the same radii given explicitly hash the same
    explicit = EvaluationSpec(sampler="antipodal", params={"alpha": math.pi / 6, "s_min": 0.0}, n=50, eps=want, simulate=False)
    assert back.evaluation.content_hash() == explicit.content_hash()
    # given radii are kept
    given = bind_to_reference(row, EvaluationSpec(sampler="uniform", n=5, eps=[0.1]))
    assert given.evaluation.eps == (0.1,) and given.evaluation.eps_source is None
    with pytest.raises(SpecError, match="eps must be explicit in a job"):
        EvaluationJobSpec(
            evaluation=EvaluationSpec(sampler="uniform", n=5, simulate=False), object_id="a", reference_job_id="b", grid=COARSE
        )


def test_default_radii_cover_a_coarse_reference(box_reference, tmp_path):
    """Against a 2 cm / L = 0 reference the derived radii (1x, 2x its resolution) find covered grasps."""
    obj, ref = box_reference
    spec = EvaluationSpec(sampler="antipodal", params={"alpha": "pi/6", "s_min": "0"}, n=400, chunk_samples=200, seed=2)
    ev = evaluate_sampler(obj, ref, spec)
    want, source = default_eps(ref.spec.step, ref.spec.so3_level, spec.omega)
    assert tuple(ev.eps) == want and ev.eps_source == source
    final = [curve[-1] for curve in ev.coverage.values()]
    assert len(final) == 2 and 0 < final[0] <= final[1]
    d = ev.to_dict()
    assert d["eps_source"] == source and d["eps_mm_deg"] == pytest.approx([float(to_mm_deg(e, spec.omega)) for e in want])
    assert d["param_labels"] == {"alpha": "pi/6", "s_min": "0"}
    assert sampler_label(ev.sampler, ev.params, ev.param_labels) == "antipodal(π/6, 0)"
    assert sampler_label(ev.sampler, ev.params) == "antipodal(0.524, 0)"
    png = tmp_path / "coverage.png"
    plot_curves([ev], png, title=sampler_label(ev.sampler, ev.params, ev.param_labels))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_draws_every_radius_with_a_legend_in_both_units(box_reference, tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    obj, ref = box_reference
    ev = evaluate_sampler(obj, ref, EvaluationSpec(sampler="uniform", n=60, chunk_samples=60, eps=[0.3, 0.6, 0.9]))
    seen = {}
    monkeypatch.setattr(plt, "close", lambda fig: seen.setdefault("fig", fig))  # keep the figure to read it back
    plot_curves([ev], tmp_path / "p.png", title="t")
    left = seen["fig"].axes[0]
    labels = [line.get_label() for line in left.get_lines()]
    assert len(labels) == 3
    for e, label in zip((0.3, 0.6, 0.9), labels):
        assert f"ε = {e:.3g} rad ({float(to_mm_deg(e, ev.omega)):.3g} mm-deg)" in label
    assert [t.get_text() for t in left.get_legend().get_texts()] == labels
