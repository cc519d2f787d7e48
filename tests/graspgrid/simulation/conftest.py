"""Fixtures of the simulation tests: synthetic objects (a box, a thin-walled cup), a session decomposition cache."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from graspgrid.objects.catalog import resolve_object
from graspgrid.objects.mesh import load_object

TCP_Z = 0.1034  # pad centre on the approach axis [m]
FINGERTIP_Z = 0.1122


def hand_pose(R_obj_in_hand, c_obj_in_hand) -> np.ndarray:
    """(4,4) hand pose in the object frame, given the object's rotation and origin in the hand frame."""
    R = np.asarray(R_obj_in_hand, float)
    T = np.eye(4)
    T[:3, :3] = R.T
    T[:3, 3] = -R.T @ np.asarray(c_obj_in_hand, float)
    return T


def rot_y(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


# The 5 x 5 x 10 cm box with its 10 cm (object z) axis along the hand's y: the fingers
# (±x) close across a 5 cm side, the approach (+z) runs along the other 5 cm side.
BOX_ACROSS_5CM = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])


@pytest.fixture(scope="session")
def sim_cache(tmp_path_factory):
    """A decomposition cache shared by the simulation tests of one session."""
    return tmp_path_factory.mktemp("coacd")


@pytest.fixture(scope="session")
def box():
    return resolve_object("builtin:box")


def make_cup(outer_r=0.04, wall=0.005, height=0.08, bottom=0.005, sections=48):
    outer = trimesh.creation.cylinder(radius=outer_r, height=height, sections=sections)
    inner = trimesh.creation.cylinder(radius=outer_r - wall, height=height, sections=sections)
    inner.apply_translation([0, 0, bottom])
    cup = outer.difference(inner, engine="manifold")
    return load_object(trimesh.exchange.ply.export_ply(cup, encoding="binary"), file_type="ply", name="cup")


@pytest.fixture(scope="session")
def cup():
    """A thin-walled cup: outer radius 4 cm, 5 mm wall, 8 cm tall (z from -4 to +4 cm), 5 mm bottom."""
    return make_cup()
