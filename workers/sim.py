"""Optional simulation spec plumbing.

The MuJoCo simulation lives in :mod:`graspgrid.simulation` (another issue). Until
it exists, jobs may carry no simulation spec; once it does, a job's ``simulation``
dict is turned into its ``SimulationSpec`` here, on the controller (to validate)
and on the workers (to run).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import json

from graspgrid.errors import SpecError


def simulation_available() -> bool:
    try:
        return importlib.util.find_spec("graspgrid.simulation") is not None
    except ImportError:
        return False


def build_sim_spec(d: dict | None):
    """``dict`` -> ``graspgrid.simulation.SimulationSpec`` (None stays None); raises SpecError if invalid."""
    if d is None:
        return None
    if not simulation_available():
        raise SpecError("this build has no simulation module (graspgrid.simulation); submit the job without 'simulation'")
    cls = getattr(importlib.import_module("graspgrid.simulation"), "SimulationSpec", None)
    if cls is None:
        try:
            cls = importlib.import_module("graspgrid.simulation.spec").SimulationSpec
        except (ImportError, AttributeError):
            raise SpecError("graspgrid.simulation has no SimulationSpec") from None
    try:
        return cls.from_dict(d) if hasattr(cls, "from_dict") else cls(**d)
    except SpecError:
        raise
    except (TypeError, ValueError, KeyError) as e:
        raise SpecError(f"invalid simulation spec: {e}") from None


def sim_spec_hash(d: dict | None) -> str:
    """16-hex-digit hash of a simulation dict ("none" for no simulation)."""
    if d is None:
        return "none"
    return hashlib.sha256(json.dumps(d, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:16]


def processor_kwargs(processor_cls, sim_spec) -> dict:
    """Keyword arguments the installed ChunkProcessor accepts for simulation (none if it has no ``sim_spec``)."""
    params = inspect.signature(processor_cls).parameters
    if sim_spec is not None:
        if "sim_spec" not in params:
            raise SpecError("this build's ChunkProcessor cannot simulate (no sim_spec parameter)")
        return {"sim_spec": sim_spec}
    return {}
