"""The paper's statements about the samplers, judged from the results (no hand-written verdicts).

Every number is the mean over objects of a part's checkpoint value, at the headline ε and
per ω reading; "at common N" means the largest sample count every configuration reached
(the small budget, uniform / Zhou). Verdicts: ``holds``, ``partly`` or ``fails``, by the rule
stated in each claim's ``rule`` (also written into claims.md). The headline verdict is the
one under ω = paper; the graspgrid-v1 verdict is given next to it.
"""

from __future__ import annotations

import numpy as np

PAPER_CONFIGS = ("uniform", "zhou", "approach(0,0)", "approach(0,pi)", "approach(pi/2,0)", "antipodal(pi/6,0)", "antipodal(pi/2,0)")
ZOOM_MAX = 100_000


def _key(values: dict, eps: float) -> str:
    return min(values, key=lambda k: abs(float(k) - eps))


def metric_at(parts: list[dict], label: str, n: int, metric: str, omega: str, eps: float | None) -> float | None:
    """Mean over objects of ``metric`` (cov1, robust_cov1, cov3, ...) of ``label`` at checkpoint n (None if missing)."""
    vals = []
    for p in parts:
        if p["label"] != label:
            continue
        row = next((r for r in p["checkpoints"] if r["n"] == n), None)
        if row is None or row[metric].get(omega) is None:
            return None
        v = row[metric][omega]
        vals.append(v[_key(v, eps)] if isinstance(v, dict) else v)
    return float(np.mean(vals)) if vals else None


def _ranking(parts, labels, n, metric, omega, eps) -> list[tuple[str, float]]:
    vals = [(lab, metric_at(parts, lab, n, metric, omega, eps)) for lab in labels]
    return sorted(((lab, v) for lab, v in vals if v is not None), key=lambda x: -x[1])


def _kendall_tau(a: list[str], b: list[str]) -> float:
    pos = {x: i for i, x in enumerate(b)}
    n, s = len(a), 0
    for i in range(n):
        for j in range(i + 1, n):
            s += 1 if pos[a[i]] < pos[a[j]] else -1
    return s / max(1, n * (n - 1) // 2)


def _judge(parts: list[dict], settings: dict, omega: str, at_eps_mm: float) -> list[dict]:
    """The six verdicts under ``omega`` at ``at_eps_mm`` [mm-deg], one of the run's ε."""
    eps_mm = settings["eps"]
    om = settings["omegas"][omega]
    eps = at_eps_mm * om * 1e-3
    labels = [lab for lab in PAPER_CONFIGS if any(p["label"] == lab for p in parts)]
    n_of = {lab: max(p["n"] for p in parts if p["label"] == lab) for lab in labels}
    common = min(n_of.values())
    zoom_n = min(ZOOM_MAX, common)
    out = []
    rank = _ranking(parts, labels, common, "cov1", omega, eps)
    order = [lab for lab, _ in rank]
    rounded = [(lab, round(v, 4)) for lab, v in rank]

    # 1. uniform reaches full cov1
    u = {f"{e:g}": metric_at(parts, "uniform", n_of.get("uniform", 0), "cov1", omega, e * om * 1e-3) for e in eps_mm}
    top = u[f"{at_eps_mm:g}"]
    v = "fails" if top is None else "holds" if top >= 0.95 else "partly" if top >= 0.8 else "fails"
    out.append(
        {
            "id": "uniform_full",
            "claim": "uniform reaches full cov1",
            "rule": "uniform's final cov1 at the ε judged: ≥ 95 % holds, ≥ 80 % partly",
            "verdict": v,
            "numbers": {"n": n_of.get("uniform"), "cov1_by_eps_mm": u},
        }
    )
    # 2. approach(0,0) worst, 3. approach(pi/2,0) second best (cov1 at the headline ε, common N)
    pos = order.index("approach(0,0)") if "approach(0,0)" in order else None
    v = "fails" if pos is None else "holds" if pos == len(order) - 1 else "partly" if pos == len(order) - 2 else "fails"
    out.append(
        {
            "id": "approach_00_worst",
            "claim": "approach(0,0) is worst",
            "rule": "rank of cov1 at the headline ε at common N: last holds, second to last partly",
            "verdict": v,
            "numbers": {"n": common, "ranking": rounded},
        }
    )
    pos = order.index("approach(pi/2,0)") if "approach(pi/2,0)" in order else None
    v = "fails" if pos is None else "holds" if pos == 1 else "partly" if pos in (0, 2) else "fails"
    out.append(
        {
            "id": "approach_pi2_second",
            "claim": "approach(π/2,0) is second best",
            "rule": "rank of cov1 at the headline ε at common N: 2nd holds, 1st or 3rd partly",
            "verdict": v,
            "numbers": {"n": common, "ranking": rounded},
        }
    )
    # 4. antipodal saturates near 70-75 %
    per = {}
    for lab in (x for x in labels if x.startswith("antipodal")):
        n = n_of[lab]
        parts_l = [p for p in parts if p["label"] == lab]
        earlier = max((r["n"] for r in parts_l[0]["checkpoints"] if r["n"] <= n / 10), default=parts_l[0]["checkpoints"][0]["n"])
        final, before = metric_at(parts, lab, n, "cov1", omega, eps), metric_at(parts, lab, earlier, "cov1", omega, eps)
        gain = None if final is None or before is None else final - before
        ok = final is not None and 0.65 <= final <= 0.80 and gain is not None and gain < 0.05
        per[lab] = {"n": n, "final": final, "from_n": earlier, "gain_last_decade": gain, "ok": ok}
    oks = [d["ok"] for d in per.values()]
    v = "holds" if oks and all(oks) else "partly" if any(oks) else "fails"
    out.append(
        {
            "id": "antipodal_saturates",
            "claim": "antipodal saturates near 70–75 %",
            "rule": "per antipodal configuration: final cov1 at the headline ε in [65, 80] % and < 5 points gained over "
            "the last decade of samples; all holds, some partly",
            "verdict": v,
            "numbers": per,
        }
    )
    # 5. antipodal(pi/6,0) best within the first 100k samples
    # only counts every configuration was checkpointed at: the log-spaced counts differ with the
    # budget, and a ranking missing the 1 M parts would crown uniform or Zhou by default
    counts = [{r["n"] for r in p["checkpoints"]} for p in parts if p["label"] in labels]
    shared = set.intersection(*counts) if counts else set()
    zoom = sorted(n for n in shared if 5000 <= n <= zoom_n)
    best = [(n, (_ranking(parts, labels, n, "cov1", omega, eps) or [("", 0)])[0][0]) for n in zoom]
    share = float(np.mean([b == "antipodal(pi/6,0)" for _, b in best])) if best else 0.0
    at = _ranking(parts, labels, zoom_n, "cov1", omega, eps)
    first = at[0][0] if at else None
    v = "holds" if first == "antipodal(pi/6,0)" and share >= 0.8 else "partly" if first == "antipodal(pi/6,0)" or share >= 0.5 else "fails"
    out.append(
        {
            "id": "antipodal_pi6_best_100k",
            "claim": "antipodal(π/6) is best within the first 100k samples",
            "rule": "best cov1 at the headline ε at 100k and at ≥ 80 % of the checkpoints 5k..100k holds; one of the two partly",
            "verdict": v,
            "numbers": {"n": zoom_n, "ranking": [(lab, round(x, 4)) for lab, x in at], "best_share_of_checkpoints": share, "best_at": best},
        }
    )
    # 6. the robust-coverage ranking is unchanged
    rrank = _ranking(parts, labels, common, "robust_cov1", omega, eps)
    rorder = [lab for lab, _ in rrank]
    if len(rorder) == len(order) and rorder:
        tau = _kendall_tau(order, rorder)
        v = "holds" if rorder == order else "partly" if tau >= 0.6 else "fails"
    else:  # an empty robust set (no grasp reaches γ) has no ranking
        tau, v = None, "n/a" if not rorder else "fails"
    out.append(
        {
            "id": "robust_ranking_unchanged",
            "claim": "the robust-coverage ranking is unchanged",
            "rule": "order by robust cov1 at the headline ε at common N equals the cov1 order holds; Kendall τ ≥ 0.6 partly",
            "verdict": v,
            "numbers": {"n": common, "cov1_order": order, "robust_order": rorder, "kendall_tau": tau},
        }
    )
    return out


def judge_claims(results: dict) -> list[dict]:
    """The claims under ω = paper, each with the graspgrid-v1 verdict and numbers beside it.

    ``by_eps`` repeats every verdict at each ε of the run (per ω): a claim about ranks can hold at
    one radius and fail at another, and at a radius where every sampler saturates the ranks are noise.
    """
    parts, settings = results["parts"], results["settings"]
    at = {f"{e:g}": {w: _judge(parts, settings, w, e) for w in settings["omegas"]} for e in settings["eps"]}
    by = at[f"{settings['headline_eps']:g}"]  # the headline ε is one of the run's (parse_args checks it)
    primary = next(iter(by))
    claims = []
    for i, c in enumerate(by[primary]):
        claims.append(
            {
                **c,
                "omega": primary,
                "by_omega": {w: {"verdict": by[w][i]["verdict"], "numbers": by[w][i]["numbers"]} for w in by},
                "by_eps": {e: {w: at[e][w][i]["verdict"] for w in at[e]} for e in at},
            }
        )
    return claims


def _fmt(x) -> str:
    if isinstance(x, float):
        return f"{100 * x:.1f} %" if 0 <= x <= 1 else f"{x:.3g}"
    if isinstance(x, (list, tuple)) and x and isinstance(x[0], (list, tuple)):
        return ", ".join(f"{a} {_fmt(b)}" for a, b in x)
    if isinstance(x, dict):  # Kendall's τ is a correlation in [-1, 1], not a share
        return "; ".join(f"{k}: {f'{v:.2f}' if k == 'kendall_tau' and v is not None else _fmt(v)}" for k, v in x.items())
    return str(x)


def write_claims(results: dict, claims: list[dict], path) -> None:
    """claims.md: one section per claim, its rule, the verdict per ω and the numbers behind it."""
    s = results["settings"]
    lines = [
        "# The paper's claims, judged from this run",
        "",
        f"Generated by `bench/compare_samplers.py` from `results.json`. Headline ε = {s['headline_eps']:g} mm-deg; "
        f"objects {', '.join(o['name'] for o in s['objects'])}; mean over objects. Numbers of cov1 in % of R.",
        "",
        "| claim | ω = paper | ω = graspgrid-v1 |",
        "| --- | --- | --- |",
    ]
    for c in claims:
        lines.append(
            f"| {c['claim']} | **{c['by_omega']['paper']['verdict']}** | {c['by_omega'].get('graspgrid-v1', {}).get('verdict', '–')} |"
        )
    eps_keys = list(claims[0].get("by_eps", {})) if claims else []
    if eps_keys:
        lines += [
            "",
            "The same rules at every ε of the run (verdict under ω = paper / graspgrid-v1):",
            "",
            "| claim | " + " | ".join(f"ε = {e} mm-deg" for e in eps_keys) + " |",
            "| --- |" + " --- |" * len(eps_keys),
        ]
        for c in claims:
            cells = [" / ".join(c["by_eps"][e].values()) for e in eps_keys]
            lines.append(f"| {c['claim']} | " + " | ".join(cells) + " |")
    for c in claims:
        lines += ["", f"## {c['claim']}", "", f"Rule: {c['rule']}.", ""]
        for w, d in c["by_omega"].items():
            lines.append(f"* ω = {w}: **{d['verdict']}** — " + _fmt(d["numbers"]))
    path.write_text("\n".join(lines) + "\n")
