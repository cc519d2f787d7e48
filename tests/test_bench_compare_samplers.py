"""End to end: bench/compare_samplers.py on the built-in box at a coarse grid with small budgets.

Checks that a run stopped after a part, and one stopped in the middle of a part, continue where
they stopped and give the same results as an uninterrupted run; that cov1 never decreases with
the number of samples; that the streamed state is exact (covered == d ≤ ε, d = brute-force
nearest-sample distance); and that every claim gets a computed verdict.
"""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "bench" / "compare_samplers.py"
SMALL = ["--objects", "builtin:box", "--fine-objects", "", "--step", "0.03", "--level", "1", "--n-large", "1500", "--n-small", "1000"]
SMALL += ["--batch", "600", "--sim-n", "40", "--eps", "20", "30", "50", "--headline-eps", "30"]

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("compare_samplers")]  # ~2 min: one module fixture


def _run(tmp: Path, name: str, *extra: str, jobs: str = "1") -> subprocess.CompletedProcess:
    cmd = [sys.executable, str(SCRIPT), *SMALL, "--jobs", jobs, "--out", str(tmp / "work"), "--docs", str(tmp / name), *extra]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=900)


def _comparable(results: dict) -> list:
    """Every part's checkpoints and counts, without timings, in a fixed order."""
    out = []
    for p in sorted(results["parts"], key=lambda p: (p["object"], p["label"])):
        rows = [{k: v for k, v in r.items() if k != "sampling_cpu_s"} for r in p["checkpoints"]]
        out.append((p["object"], p["label"], p["n"], p["attempts"], p["precision"], rows))
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cs")
    full = _run(tmp / "a", "docs", jobs="2")
    assert full.returncode == 0, full.stderr[-3000:]
    stopped = _run(tmp / "b", "docs", "--stop-after-parts", "2")
    assert stopped.returncode == 75, stopped.stderr[-3000:]
    mid = _run(tmp / "b", "docs", "--stop-after-batches", "1")  # stops inside the third part
    assert mid.returncode == 75, mid.stderr[-3000:]
    resumed = _run(tmp / "b", "docs")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    return tmp, json.loads((tmp / "a" / "docs" / "results.json").read_text()), json.loads((tmp / "b" / "docs" / "results.json").read_text())


def test_resumed_run_equals_uninterrupted_run(runs):
    _, a, b = runs
    assert len(a["parts"]) == 7
    assert _comparable(a) == _comparable(b)
    assert all(p["batches"][-1]["n"] == p["n"] for p in b["parts"])


def test_cov1_non_decreasing_and_robust_within_bounds(runs):
    _, a, _ = runs
    for p in a["parts"]:
        ns = [r["n"] for r in p["checkpoints"]]
        assert ns == sorted(set(ns)) and ns[-1] == p["n"]
        for w in a["settings"]["omegas"]:
            for key in p["checkpoints"][0]["cov1"][w]:
                curve = [r["cov1"][w][key] for r in p["checkpoints"]]
                assert all(x <= y for x, y in itertools.pairwise(curve)), (p["label"], w, key)
                assert curve[0] >= 0.0 and curve[-1] <= 1.0
            cov3 = [r["cov3"][w] for r in p["checkpoints"]]
            assert all(x <= y + 1e-15 for x, y in itertools.pairwise(cov3))


def test_streamed_state_is_exact(runs):
    """The final state of one part against a brute-force ρ matrix over all its samples."""
    sys.path.insert(0, str(ROOT / "bench"))
    from experiment.settings import read_json
    from experiment.stream import _object

    from graspgrid.scoring.evaluation import draw_sample_chunk
    from graspgrid.scoring.evaluation_spec import EvaluationSpec
    from graspgrid.scoring.metrics import rho_matrix, within

    tmp, a, _ = runs
    ref = next(iter(a["references"]))
    prep = np.load(Path(ref["dataset"]).parent / "prepared.npz")
    parts_dir = tmp / "a" / "work" / "builtin_box" / "parts"
    meta = read_json(parts_dir / "approach_pi_2_0_.json")
    state = np.load(parts_dir / meta["npz"])
    obj, filt = _object("builtin:box")
    spec = EvaluationSpec(
        sampler="approach", params={"alpha": math.pi / 2, "beta": 0.0}, n=1500, chunk_samples=600, seed=0
    ).with_canonical_params(obj)
    chunks = [draw_sample_chunk(obj, spec, k, feasibility=filt) for k in range(spec.num_sample_chunks)]
    T = np.concatenate([c.positions for c in chunks])
    Q = np.concatenate([c.quats for c in chunks])
    for w, om in a["settings"]["omegas"].items():
        d = rho_matrix(prep["positions"], prep["quats"], T, Q, omega=om).min(axis=1)
        np.testing.assert_allclose(state[f"d_{w}"], d, rtol=1e-12, atol=1e-12)
        eps = np.asarray(a["settings"]["eps_rad"][w])
        np.testing.assert_array_equal(state[f"covered_{w}"], within(d[None, :], eps[:, None]))


def test_claims_computed(runs):
    tmp, a, _ = runs
    ids = [c["id"] for c in a["claims"]]
    assert ids == [
        "uniform_full",
        "approach_00_worst",
        "approach_pi2_second",
        "antipodal_saturates",
        "antipodal_pi6_best_100k",
        "robust_ranking_unchanged",
    ]
    for c in a["claims"]:
        assert c["verdict"] in ("holds", "partly", "fails", "n/a")
        assert set(c["by_omega"]) == {"paper", "graspgrid-v1"}
        assert set(c["by_eps"]) == {"20", "30", "50"}
        assert all(set(v) == {"paper", "graspgrid-v1"} for v in c["by_eps"].values())
        # the headline column of the per-ε matrix is the headline verdict itself
        assert c["by_eps"]["30"]["paper"] == c["verdict"]
    ranking = a["claims"][1]["numbers"]["ranking"]
    values = [v for _, v in ranking]
    assert values == sorted(values, reverse=True) and len(ranking) == 7
    text = (tmp / "a" / "docs" / "claims.md").read_text()
    assert all(c["claim"] in text for c in a["claims"])
    table = (tmp / "a" / "docs" / "table.md").read_text().splitlines()
    rows = [line for line in table if line.startswith("| builtin_box | `")]
    assert len(rows) == len(a["parts"]) == 7
    for p in a["parts"]:  # each part's row carries its own final cov1 at the headline ε
        row = next(line for line in rows if f"`{p['label']}`" in line)
        c1 = p["checkpoints"][-1]["cov1"]["paper"]
        assert f"{100 * c1[min(c1, key=lambda k: abs(float(k) - a['settings']['eps_rad']['paper'][1]))]:.1f}" in row
    for name in ("cov1.png", "cov3.png", "robust_cov1.png", "cov1_graspgrid-v1.png"):
        assert (tmp / "a" / "docs" / name).stat().st_size > 10_000
