"""Frame conversions every format shares: a translation along the hand's z, and the Panda-frame shift.

A Panda-frame grasp (the Franka hand's base, approach +z, fingers ±x: ACRONYM, Contact-GraspNet) is given to
another gripper ``g`` by keeping its axes and its TCP: ``T_g = T_panda @ Tz(P - G)`` with P, G the pad centres'
heights (``tcp_z``, metres) of graspgrid's ``franka_panda`` and of ``g`` — the identity for the Panda itself.
"""

from __future__ import annotations

import numpy as np

from graspgrid.grippers.description import GripperDescription


def tz(d: float) -> np.ndarray:
    """(4,4) translation by ``d`` [m] along z."""
    T = np.eye(4)
    T[2, 3] = d
    return T


def panda_shift(gripper: GripperDescription) -> float:
    """P - G [m]: a Panda-frame pose becomes ``gripper``'s by ``T @ Tz(P - G)`` (same axes, same TCP)."""
    from graspgrid.grippers.builtins import franka_panda

    return float(franka_panda().tcp_z - gripper.tcp_z)
