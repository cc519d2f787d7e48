"""Grasp samplers of the paper's evaluation (Eppner et al. 2019, Sec. 3), scored against the dense grid.

One module per family: :mod:`.uniform`, :mod:`.zhou`, :mod:`.approach`, :mod:`.antipodal`;
shared machinery in :mod:`.base`. :mod:`.adaptive` is the simulation-guided sampler (issue 23): it
needs labels back (``propose`` / ``observe``, driven by ``adaptive.run_adaptive``), so it is not in
:data:`SAMPLERS` (the evaluation jobs' samplers draw without feedback) and is imported from its module
(it builds its explorers with :func:`make_sampler`, so this package does not import it). Use :func:`make_sampler`
(name + paper-named parameters, angles in radians) and :func:`graspgrid.samplers.base.draw_feasible`.

Output: hand poses of the ACRONYM hand frame (origin at the hand base, approach +z,
fingers along ±x; TCP at z = gripper.tcp_z) in the object frame; positions [m],
quaternions (w, x, y, z).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np

from graspgrid.errors import SpecError
from graspgrid.samplers.antipodal import AntipodalSampler
from graspgrid.samplers.approach import ApproachSampler
from graspgrid.samplers.base import DrawResult, draw_feasible
from graspgrid.samplers.params import check_number, parse_number
from graspgrid.samplers.uniform import UniformSampler
from graspgrid.samplers.zhou import ZhouSampler

SAMPLERS: dict[str, type[UniformSampler] | type[ZhouSampler] | type[ApproachSampler] | type[AntipodalSampler]] = {
    "uniform": UniformSampler,
    "zhou": ZhouSampler,
    "approach": ApproachSampler,
    "antipodal": AntipodalSampler,
}

# The configurations the paper evaluates, pseudo-random; `+qmc=sobol` variants in bench.
CONFIGURATIONS = {
    "uniform": ("uniform", {}),
    "zhou": ("zhou", {}),
    "approach(0,0)": ("approach", {"alpha": 0.0, "beta": 0.0}),
    "approach(0,pi)": ("approach", {"alpha": 0.0, "beta": math.pi}),
    "approach(pi/2,0)": ("approach", {"alpha": math.pi / 2, "beta": 0.0}),
    "antipodal(pi/6,0)": ("antipodal", {"alpha": math.pi / 6, "s_min": 0.0}),
    "antipodal(pi/2,0)": ("antipodal", {"alpha": math.pi / 2, "s_min": 0.0}),
}


# Parameters whose value is a word, not a number; every other parameter is numeric.
TEXT_PARAMS = frozenset({"qmc"})
PARAM_NAMES = tuple(sorted({p for cls in SAMPLERS.values() for p in cls.PARAMS}))


def parse_param(name: str, value) -> float | str:
    """One parameter value -> float (numeric parameters) or str (``qmc``).

    Numeric parameters take a number or a string of the bounded grammar of
    :func:`graspgrid.samplers.params.parse_number` ('pi/6', '-pi/4', '0.5'); raises SpecError naming
    the parameter and the reason. Ranges are the sampler's to check.
    """
    if name in TEXT_PARAMS:
        return value.strip() if isinstance(value, str) else value
    if isinstance(value, str):
        return parse_number(name, value)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):  # numpy scalars are Real too
        raise SpecError(f"parameter {name!r}: expected a number or an expression like 'pi/6', got {value!r}")
    return check_number(name, value)


def sampler_params(name: str, params: Mapping | None) -> dict[str, float | str]:
    """Check sampler ``name`` and its parameter names, and parse every value (:func:`parse_param`).

    Cheap (no object needed): the REST model and the CLI call it before any other work.
    """
    if name not in SAMPLERS:
        raise SpecError(f"unknown sampler {name!r}; known: {sorted(SAMPLERS)}")
    cls = SAMPLERS[name]
    params = dict(params or {})
    unknown = set(params) - set(cls.PARAMS)
    if unknown:
        raise SpecError(f"sampler {name!r} has no parameter(s) {sorted(unknown)}; it takes {sorted(cls.PARAMS)}")
    return {k: parse_param(k, v) for k, v in params.items()}


def make_sampler(name: str, obj, gripper, *, seed: int | np.random.SeedSequence = 0, params: Mapping | None = None):
    """Build sampler ``name`` for ``obj`` with a seeded Generator; ``params`` by the paper's names.

    Raises SpecError for an unknown sampler, an unknown parameter or a value out of range.
    """
    parsed: dict[str, Any] = sampler_params(name, params)  # each sampler checks its own values
    return SAMPLERS[name](obj, gripper, np.random.default_rng(seed), **parsed)


__all__ = [
    "CONFIGURATIONS",
    "PARAM_NAMES",
    "SAMPLERS",
    "TEXT_PARAMS",
    "DrawResult",
    "draw_feasible",
    "make_sampler",
    "parse_param",
    "sampler_params",
]
