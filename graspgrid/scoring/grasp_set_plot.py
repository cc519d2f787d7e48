"""Benchmark tables and Fig. 4-style plots: grasp sets and built-in sampler evaluations side by side.

One reference, any number of *entries*. An entry is a scored grasp set (``score.json`` of a benchmark job,
:mod:`graspgrid.scoring.grasp_set_score`) or a sampler evaluation (``curves.json`` of an evaluation job,
:mod:`graspgrid.scoring.evaluation`), brought to one row by :func:`entry_row`: grasps (a sampler's feasible
samples), feasible share (a sampler's feasible samples / candidates drawn), precision, cov1 per ε, cov3,
robust cov1 per ε, CPU-seconds, and the curve of cov1 and precision vs the number of grasps. Radii are keyed
as their ``f"{eps:.6g}"`` [rad]; entries scored with the same reference and ω share them.

:func:`plot_grasp_set` draws coverage and precision vs the number of grasps (log x, one colour per entry,
one line style per ε); :func:`write_report` writes ``report.md``, ``report.json`` and ``coverage.png``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from graspgrid.scoring.metrics import to_mm_deg


def entry_row(d: dict) -> dict:
    """One table row (and curve) of a grasp set's score dict or a sampler evaluation's curves dict."""
    if "coverage" in d:  # a sampler evaluation
        last = {k: v[-1] for k, v in d["coverage"].items()} if d["checkpoints"] else {}
        robust = {k: v[-1] for k, v in d["robust_coverage"].items()} if d.get("robust_coverage") and d["checkpoints"] else None
        return {
            "label": d.get("label") or d.get("sampler"),
            "kind": "sampler",
            "id": d.get("evaluation_id"),
            "grasps": d.get("samples", d["checkpoints"][-1] if d["checkpoints"] else 0),
            "feasible_share": d["samples"] / d["attempts"] if d.get("attempts") else None,
            "precision": d["precision"][-1] if d.get("precision") else None,
            "cov1": last,
            "cov3": d.get("cov3"),
            "robust_cov1": robust,
            "cpu_seconds": d["cpu_seconds"][-1] if d.get("cpu_seconds") else None,
            "omega": d.get("omega"),
            "curve": {"n": d["checkpoints"], "cov1": d["coverage"], "precision": d.get("precision")},
        }
    return {
        "label": d.get("label") or d.get("grasp_set"),
        "kind": "grasp_set",
        "id": d.get("benchmark_id"),
        "format": d.get("format"),
        "grasps": d["grasps"],
        "feasible_share": d.get("feasible_share"),
        "precision": d.get("precision"),
        "cov1": d["cov1"],
        "cov3": d.get("cov3"),
        "robust_cov1": d.get("robust_cov1"),
        "cpu_seconds": d.get("cpu_seconds"),
        "omega": d.get("omega"),
        "curve": {"n": d["curves"]["n"], "cov1": d["curves"]["cov1"], "precision": d["curves"].get("precision")},
    }


def _fmt(v, pct: bool = False) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    return f"{100 * v:.1f} %" if pct else f"{v:.3f}"


def _eps_keys(rows: list[dict]) -> list[str]:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r["cov1"] if k not in keys]
    return sorted(keys, key=float)


def markdown_table(rows: list[dict], omega: float | None = None) -> str:
    """The comparison table as Markdown (ε in rad and, with ``omega``, mm-deg)."""
    keys = _eps_keys(rows)

    def eps_name(k: str) -> str:
        return f"ε={float(k):.3g}" + (f" ({float(to_mm_deg(float(k), omega)):.3g} mm-deg)" if omega else "")

    head = ["entry", "kind", "grasps", "feasible", "precision", *[f"cov1 {eps_name(k)}" for k in keys], "cov3"]
    head += [f"robust cov1 {eps_name(k)}" for k in keys] + ["CPU-s"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        robust = r.get("robust_cov1") or {}
        cells = [str(r["label"]), r["kind"], f"{r['grasps']:,}", _fmt(r.get("feasible_share"), True), _fmt(r.get("precision"))]
        cells += [_fmt(r["cov1"].get(k)) for k in keys] + [_fmt(r.get("cov3"))]
        cells += [_fmt(robust.get(k)) for k in keys] + ["–" if r.get("cpu_seconds") is None else f"{r['cpu_seconds']:.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_grasp_set(entries: list[dict], path, *, title: str = "") -> None:
    """PNG: cov1 (per ε) and precision vs number of grasps, log x, for score / curves dicts or rows (Fig. 4 style)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [e if "curve" in e else entry_row(e) for e in entries]
    styles = ("-", "--", ":", "-.")
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for i, r in enumerate(rows):
        color, curve = f"C{i % 10}", r["curve"]
        for j, (k, ys) in enumerate(sorted(curve["cov1"].items(), key=lambda kv: float(kv[0]))):
            axes[0].plot(curve["n"], ys, marker="o", ms=3, color=color, linestyle=styles[j % 4], label=f"{r['label']}, ε={float(k):.3g}")
        if curve.get("precision"):
            axes[1].plot(curve["n"], curve["precision"], marker="o", ms=3, color=color, label=str(r["label"]))
    x_label = "number of grasps (a sampler's: feasible samples)"
    for ax, yl in zip(axes, ("coverage cov1", "precision (successes / grasps)")):
        ax.set_xscale("log")
        ax.set_xlabel(x_label)
        ax.set_ylabel(yl)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(True, which="both", alpha=0.3)
        if rows:
            ax.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_report(out_dir, reference: dict, entries: list[dict]) -> dict:
    """Write ``report.md``, ``report.json`` and ``coverage.png`` under ``out_dir``; returns the JSON document.

    ``reference`` : what to say about the reference (job id, object, grid, references, ε source).
    ``entries`` : score dicts of grasp sets and curves dicts of sampler evaluations, in table order.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = [entry_row(e) for e in entries]
    omega = next((r["omega"] for r in rows if r.get("omega")), None)
    plot_grasp_set(rows, out / "coverage.png", title=f"grasp sets vs reference {str(reference.get('job_id', ''))[:8]}")
    doc = {"reference": reference, "entries": rows, "files": {"markdown": "report.md", "plot": "coverage.png"}}
    (out / "report.json").write_text(json.dumps(doc, indent=1, sort_keys=True, allow_nan=False))
    ref_line = ", ".join(f"{k}: {v}" for k, v in reference.items())
    md = [
        "# Grasp set benchmark",
        "",
        f"Reference: {ref_line}",
        "",
        markdown_table(rows, omega),
        "",
        "Grasps: a grasp set's size; a sampler's feasible samples. Feasible: share of a set that passes the collision and "
        "closing-region filter (a sampler's: feasible samples / candidates drawn). Precision: successes / grasps (infeasible "
        "grasps are failures). cov1 of the feasible grasps; ε in rad of ρ.",
        "",
        "![coverage and precision vs number of grasps](coverage.png)",
        "",
    ]
    (out / "report.md").write_text("\n".join(md))
    return doc
