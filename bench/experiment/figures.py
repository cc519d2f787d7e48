"""Figures of the sampler comparison (matplotlib Agg), in the style of the paper's Fig. 4.

One PNG per metric and ω reading: ``cov1[_<ω>].png`` (one row per ε), ``robust_cov1[_<ω>].png``
(one row per ε) and ``cov3[_<ω>].png``; ω = paper has no suffix (the docs' figures). Columns: the
metric against the number of feasible samples (log x), against the sampler's CPU-seconds
(sampling + filtering, log x) and a zoom on the first 100k samples (linear x). Each line is the
mean over objects and the band ± one standard deviation. Against CPU-seconds each object's curve is
interpolated in log CPU onto a common grid spanning the range every object's curve covers.
"""

from __future__ import annotations

import numpy as np

from .claims import PAPER_CONFIGS, _key

ZOOM_MAX = 100_000


def _series(parts: list[dict], label: str, metric: str, omega: str, eps: float | None):
    """(n (k,), cpu (objects, k), values (objects, k)) over the checkpoints all objects share."""
    ps = [p for p in parts if p["label"] == label]
    ns = sorted(set.intersection(*[{r["n"] for r in p["checkpoints"]} for p in ps]))
    cpu, val = [], []
    for p in ps:
        rows = {r["n"]: r for r in p["checkpoints"]}
        cpu.append([rows[n]["sampling_cpu_s"] for n in ns])
        vs = []
        for n in ns:
            v = rows[n][metric].get(omega)
            vs.append(np.nan if v is None else v[_key(v, eps)] if isinstance(v, dict) else v)
        val.append(vs)
    return np.asarray(ns, float), np.asarray(cpu, float), np.asarray(val, float)


def _band(ax, x, v, **kw):
    m, s = np.nanmean(v, axis=0), np.nanstd(v, axis=0)
    (line,) = ax.plot(x, m, **kw)
    ax.fill_between(x, m - s, m + s, color=line.get_color(), alpha=0.15, linewidth=0)


def _cpu_grid(cpu: np.ndarray, v: np.ndarray):
    lo, hi = np.nanmax(np.maximum(cpu[:, 0], 1e-6)), np.nanmin(cpu[:, -1])
    if not hi > lo:
        return None, None
    g = np.geomspace(lo, hi, 60)
    return g, np.asarray([np.interp(np.log(g), np.log(np.maximum(c, 1e-9)), vv) for c, vv in zip(cpu, v)])


def plot_metric(results: dict, metric: str, omega: str, eps_list: list[float | None], row_titles: list[str], path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parts = results["parts"]
    labels = list(dict.fromkeys(p["label"] for p in parts))
    labels.sort(key=lambda x: PAPER_CONFIGS.index(x) if x in PAPER_CONFIGS else len(PAPER_CONFIGS))
    fig, axes = plt.subplots(len(eps_list), 3, figsize=(16, 3.8 * len(eps_list)), squeeze=False)
    for r, eps in enumerate(eps_list):
        for i, lab in enumerate(labels):
            n, cpu, v = _series(parts, lab, metric, omega, eps)
            if not len(n) or np.all(np.isnan(v)):
                continue
            kw = dict(color=f"C{i % 10}", ls="--" if "sobol" in lab else "-", lw=1.4, label=lab)
            _band(axes[r, 0], n, v, **kw)
            g, gv = _cpu_grid(cpu, v)
            if g is not None:
                _band(axes[r, 1], g, gv, **kw)
            z = n <= ZOOM_MAX
            _band(axes[r, 2], n[z], v[:, z], **kw)
        for c, xl in enumerate(("feasible samples", "CPU-seconds of the sampler (sampling + filtering)", "feasible samples (first 100k)")):
            ax = axes[r, c]
            if c < 2 and ax.lines:
                ax.set_xscale("log")
            ax.set_xlabel(xl)
            ax.set_ylabel(row_titles[r])
            ax.grid(True, which="both", alpha=0.3)
    if axes[0, 0].lines:
        axes[0, 0].legend(fontsize=7, loc="upper left")
    objs = ", ".join(o["name"] for o in results["settings"]["objects"])
    fig.suptitle(f"{metric} (ω = {omega}), mean ± std over {objs}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_all(results: dict, docs) -> list[str]:
    """Every figure (both ω readings) into ``docs``; returns the file names."""
    s = results["settings"]
    names = []
    for omega, om in s["omegas"].items():
        suffix = "" if omega == "paper" else f"_{omega}"
        eps = [e * om * 1e-3 for e in s["eps"]]
        titles = [f"cov1, ε = {e:g} mm-deg" for e in s["eps"]]
        for metric, el, tl in (
            ("cov1", eps, titles),
            ("robust_cov1", eps, ["robust " + t for t in titles]),
            ("cov3", [None], ["cov3"]),
        ):
            name = f"{metric}{suffix}.png"
            plot_metric(results, metric, omega, el, tl, docs / name)
            names.append(name)
    return names
