"""The sampler comparison's claim verdicts (bench/experiment/claims.py) on hand-built results.

Parts of the two budgets have different log-spaced checkpoints; a ranking at a count only the
small-budget parts have must not crown uniform or Zhou. "uniform reaches full cov1" is judged at
the ε in question, so a saturated large ε does not make it hold at a small one.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

from experiment.claims import PAPER_CONFIGS, judge_claims, write_claims

from graspgrid.scoring.metrics import OMEGA_READINGS as OM

EPS_MM = [10.0, 20.0]
LARGE = [10_000 * k for k in range(1, 11)] + [300_000, 1_000_000]
SMALL_ONLY = [6_010, 8_576]  # log-spaced counts of a 300 k part that a 1 M part does not have


def _row(n: int, cov: float) -> dict:
    c = {w: {f"{e * om * 1e-3:g}": cov / (1 + i) for i, e in enumerate(EPS_MM)} for w, om in OM.items()}
    return {"n": n, "sampling_cpu_s": n / 1000, "cov1": c, "robust_cov1": c, "cov3": dict.fromkeys(OM, cov)}


def _results(value) -> dict:
    """value(label, n) -> cov1 at ε = 10 (ε = 20 gets half of it)."""
    parts = []
    for obj in ("a", "b"):
        for lab in PAPER_CONFIGS:
            small = lab in ("uniform", "zhou")
            ns = sorted(set(LARGE[:10] + [300_000] + (SMALL_ONLY if small else [1_000_000])))
            parts.append({"object": obj, "label": lab, "n": ns[-1], "checkpoints": [_row(n, value(lab, n)) for n in ns]})
    settings = {"eps": EPS_MM, "headline_eps": 10.0, "omegas": OM, "objects": [{"name": "a"}, {"name": "b"}]}
    return {"settings": settings, "parts": parts}


def _value(lab: str, n: int) -> float:
    if n in SMALL_ONLY:
        return 0.99 if lab in ("uniform", "zhou") else 0.0
    base = {"antipodal(pi/6,0)": 0.9, "approach(pi/2,0)": 0.8, "approach(0,0)": 0.1}.get(lab, 0.5)
    return base * min(1.0, n / 300_000) if n <= 300_000 else base


def test_best_within_100k_ranks_only_shared_checkpoints():
    claims = judge_claims(_results(_value))
    best = next(c for c in claims if c["id"] == "antipodal_pi6_best_100k")
    assert [n for n, _ in best["numbers"]["best_at"]] == LARGE[:10]
    assert {lab for _, lab in best["numbers"]["best_at"]} == {"antipodal(pi/6,0)"}
    assert best["verdict"] == "holds"


def test_uniform_full_is_judged_at_each_eps():
    claims = judge_claims(_results(lambda lab, n: 0.96 if lab == "uniform" else 0.5))
    uni = next(c for c in claims if c["id"] == "uniform_full")
    # ε = 10 gets 96 %, ε = 20 half of it (48 %): holds at one, fails at the other
    assert uni["by_eps"]["10"]["paper"] == "holds" and uni["by_eps"]["20"]["paper"] == "fails"
    assert uni["verdict"] == uni["by_eps"]["10"]["paper"]


def test_rank_claims_follow_the_ranking():
    claims = {c["id"]: c for c in judge_claims(_results(_value))}
    assert claims["approach_00_worst"]["verdict"] == "holds"
    assert claims["approach_pi2_second"]["verdict"] == "holds"  # 0.9 > 0.8 > the rest
    assert claims["robust_ranking_unchanged"]["verdict"] == "holds"  # robust cov1 = cov1 here


def test_claims_markdown(tmp_path):
    results = _results(_value)
    claims = judge_claims(results)
    write_claims(results, claims, tmp_path / "claims.md")
    text = (tmp_path / "claims.md").read_text()
    assert "kendall_tau: 1.00" in text and "| ε = 10 mm-deg | ε = 20 mm-deg |" in text
    assert all(c["claim"] in text for c in claims)
