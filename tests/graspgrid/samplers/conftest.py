from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def box():
    from graspgrid.objects.catalog import resolve_object

    return resolve_object("builtin:box")


@pytest.fixture(scope="module")
def panda():
    from graspgrid.grippers.builtins import franka_panda

    return franka_panda()


@pytest.fixture(scope="module")
def box_filter(box, panda):
    from graspgrid.filtering.exact import FeasibilityFilter

    return FeasibilityFilter(box, panda)


def box_distance_to_surface(p, half=(0.025, 0.025, 0.05)):
    """Distance [m] of points (n,3) to the surface of the built-in box (centred at the origin)."""
    import numpy as np

    h = np.asarray(half)
    d = np.abs(p) - h
    outside = np.linalg.norm(np.maximum(d, 0), axis=1)
    inside = np.minimum(np.max(d, axis=1), 0)
    return np.abs(outside + inside)
