"""A job's ``simulation`` dict <-> :class:`graspgrid.simulation.SimulationSpec`.

The controller validates a submitted dict with :func:`build_sim_spec` (a bad one is a
:class:`~graspgrid.errors.SpecError`, HTTP 422); workers rebuild the spec from the same
dict and key their processor cache by :func:`sim_spec_hash`.
"""

from __future__ import annotations

from graspgrid.errors import SpecError
from graspgrid.simulation.spec import SimulationSpec


def build_sim_spec(d: dict | None) -> SimulationSpec | None:
    """``dict`` -> SimulationSpec (None stays None); raises SpecError if invalid."""
    if d is None:
        return None
    if not isinstance(d, dict):
        raise SpecError(f"simulation spec must be an object of fields, got {type(d).__name__}")
    try:
        return SimulationSpec.from_dict(d)
    except SpecError:
        raise
    except (TypeError, ValueError, KeyError) as e:
        raise SpecError(f"invalid simulation spec: {e}") from None


def sim_spec_hash(d: dict | None) -> str:
    """The spec's content hash ("none" for no simulation): equal physics, equal key."""
    return "none" if d is None else build_sim_spec(d).content_hash()
