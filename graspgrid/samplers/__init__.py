"""Grasp samplers of the paper's evaluation (Eppner et al. 2019, Sec. 3), scored against the dense grid.

One module per family: :mod:`.uniform`, :mod:`.zhou`, :mod:`.approach`, :mod:`.antipodal`;
shared machinery in :mod:`.base`. Use :func:`make_sampler` (name + paper-named
parameters, angles in radians) and :func:`graspgrid.samplers.base.draw_feasible`.

Output: hand poses of the ACRONYM hand frame (origin at the hand base, approach +z,
fingers along ±x; TCP at z = gripper.tcp_z) in the object frame; positions [m],
quaternions (w, x, y, z).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import SpecError
from .antipodal import AntipodalSampler
from .approach import ApproachSampler
from .base import DrawResult, draw_feasible
from .uniform import UniformSampler
from .zhou import ZhouSampler

SAMPLERS = {
    "uniform": UniformSampler,
    "zhou": ZhouSampler,
    "approach": ApproachSampler,
    "antipodal": AntipodalSampler,
}

# The configurations the paper evaluates (and the issue requires), pseudo-random; `+qmc=sobol` variants in bench.
CONFIGURATIONS = {
    "uniform": ("uniform", {}),
    "zhou": ("zhou", {}),
    "approach(0,0)": ("approach", {"alpha": 0.0, "beta": 0.0}),
    "approach(0,pi)": ("approach", {"alpha": 0.0, "beta": math.pi}),
    "approach(pi/2,0)": ("approach", {"alpha": math.pi / 2, "beta": 0.0}),
    "antipodal(pi/6,0)": ("antipodal", {"alpha": math.pi / 6, "s_min": 0.0}),
    "antipodal(pi/2,0)": ("antipodal", {"alpha": math.pi / 2, "s_min": 0.0}),
}


def parse_value(text: str) -> float | str:
    """'0.5', 'pi/6', '2*pi', 'sobol' -> float or str (angles may be written with pi)."""
    t = str(text).strip()
    try:
        return float(t)
    except ValueError:
        pass
    expr = t.replace("π", "pi")
    allowed = set("0123456789.+-*/() epi")
    if expr and set(expr) <= allowed and "pi" in expr:
        try:
            return float(eval(expr, {"__builtins__": {}}, {"pi": math.pi}))  # noqa: S307 - charset checked
        except Exception:
            raise SpecError(f"not a number: {text!r}") from None
    return t


def make_sampler(name: str, obj, gripper, *, seed: int = 0, params: dict | None = None):
    """Build sampler ``name`` for ``obj`` with a seeded Generator; ``params`` by the paper's names.

    Raises SpecError for an unknown sampler, an unknown parameter or a value out of range.
    """
    if name not in SAMPLERS:
        raise SpecError(f"unknown sampler {name!r}; known: {sorted(SAMPLERS)}")
    cls = SAMPLERS[name]
    params = {k: parse_value(v) if isinstance(v, str) else v for k, v in (params or {}).items()}
    unknown = set(params) - set(cls.PARAMS)
    if unknown:
        raise SpecError(f"sampler {name!r} has no parameter(s) {sorted(unknown)}; it takes {sorted(cls.PARAMS)}")
    return cls(obj, gripper, np.random.default_rng(seed), **params)


__all__ = ["CONFIGURATIONS", "SAMPLERS", "DrawResult", "draw_feasible", "make_sampler", "parse_value"]
