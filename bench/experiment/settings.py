"""Configurations, budgets, checkpoints and the atomic-write helpers of the sampler comparison.

Units: ε in mm-deg under each ω (:func:`graspgrid.scoring.metrics.mm_deg`), ρ in rad; lengths in m.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

# The paper's configurations (graspgrid.samplers.CONFIGURATIONS) and which budget each gets:
# "large" = --n-large feasible samples (approach, antipodal), "small" = --n-small (uniform, zhou:
# 100-400 candidates per feasible sample, so 1 M of them would not fit the time budget).
BUDGET_CLASS = {
    "uniform": "small",
    "zhou": "small",
    "approach(0,0)": "large",
    "approach(0,pi)": "large",
    "approach(pi/2,0)": "large",
    "antipodal(pi/6,0)": "large",
    "antipodal(pi/2,0)": "large",
}
SOBOL_VARIANTS = ("uniform", "antipodal(pi/6,0)")
OMEGAS = ("paper", "graspgrid-v1")  # both readings are computed; the figures use the first


def configurations(sobol: bool) -> dict[str, tuple[str, dict, str]]:
    """label -> (sampler, params, budget class), the paper's seven (+ Sobol variants when asked)."""
    from graspgrid.samplers import CONFIGURATIONS

    out = {label: (s, dict(p), BUDGET_CLASS[label]) for label, (s, p) in CONFIGURATIONS.items()}
    if sobol:
        for label in SOBOL_VARIANTS:
            s, p = CONFIGURATIONS[label]
            out[f"{label}+sobol"] = (s, {**p, "qmc": "sobol"}, BUDGET_CLASS[label])
    return out


def checkpoints(n: int, *, extra=(), log_count: int = 30, zoom_max: int = 100_000, zoom_step: int = 10_000) -> list[int]:
    """Sorted distinct sample counts in [1, n]: ``log_count`` log-spaced from 10 to n, every
    ``zoom_step`` up to ``zoom_max`` (the linear zoom panel), the ``extra`` counts (where parts of
    different budgets are compared) and n itself."""
    if n < 1:
        return []
    pts = set(np.unique(np.round(np.logspace(1.0, np.log10(max(n, 10)), log_count)).astype(int)).tolist())
    pts.update(range(zoom_step, min(zoom_max, n) + 1, zoom_step))
    pts.update(int(e) for e in extra)
    pts.add(n)
    return sorted(int(p) for p in pts if 1 <= p <= n)


def settings_hash(d: dict) -> str:
    """A short stable hash of a JSON-able settings dict (what a cached part was computed for)."""
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def write_json_atomic(path: Path, data) -> None:
    """Write JSON to ``path`` via a temporary file and os.replace (a killed run leaves the old file or the new one)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as f:
        json.dump(data, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def save_npz_atomic(path: Path, **arrays) -> None:
    """np.savez to ``path`` via a temporary file and os.replace."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def read_json(path: Path):
    """The JSON in ``path``, or None when it is missing or unreadable."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def safe_name(label: str) -> str:
    """A file name for a configuration label."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in label)
