"""The built-in grippers: the files shipped in this package, plus ``franka_panda_boxes`` defined in code.

A built-in is named in specs by its name; its description is a pure function of the shipped files,
so it is loaded once per process (:func:`builtin_gripper`) and its content hash can be taken
without any store (:func:`builtin_gripper_hash`).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from functools import cache
from pathlib import Path

from graspgrid.errors import SpecError
from graspgrid.grippers.description import DEFAULT_GRIPPER, GripperDescription, franka_panda_boxes
from graspgrid.grippers.files import gripper_from_file

DATA_DIR = Path(__file__).resolve().parent
BUILTIN_FILES = {
    "franka_panda": "franka_panda.yaml",  # the three convex parts of ACRONYM's collision mesh
    "robotiq_2f85": "robotiq_2f85.yaml",  # four-bar linkage fingers, mujoco_menagerie's meshes
    "umi_gripper": "umi_gripper.yaml",  # the UMI hand-held gripper (prismatic), mujoco_menagerie's meshes
}
# Built-ins defined in code rather than by a file.
_IN_CODE: dict[str, Callable[[], GripperDescription]] = {"franka_panda_boxes": franka_panda_boxes}
GRIPPER_ID = re.compile(r"^[0-9a-f]{16}$")  # a content hash: the id of an uploaded gripper

__all__ = [
    "BUILTIN_FILES",
    "DATA_DIR",
    "DEFAULT_GRIPPER",
    "GRIPPER_ID",
    "builtin_gripper",
    "builtin_gripper_hash",
    "builtin_names",
    "is_builtin",
]


def builtin_names() -> list[str]:
    """Names of the built-in grippers, sorted."""
    return sorted({*BUILTIN_FILES, *_IN_CODE})


def is_builtin(name: object) -> bool:
    return isinstance(name, str) and (name in BUILTIN_FILES or name in _IN_CODE)


@cache
def builtin_gripper(name: str) -> GripperDescription:
    """The built-in gripper ``name`` (SpecError naming the built-ins for any other name)."""
    if name in _IN_CODE:
        return _IN_CODE[name]()
    if name in BUILTIN_FILES:
        return gripper_from_file(DATA_DIR / BUILTIN_FILES[name])
    raise SpecError(f"unknown built-in gripper {name!r}; built-ins: {builtin_names()}")


def builtin_gripper_hash(name: str) -> str:
    """The content hash of the built-in gripper ``name``."""
    return builtin_gripper(name).content_hash()


def franka_panda() -> GripperDescription:
    """The Franka Emika Panda hand: the three convex parts of ACRONYM's collision mesh (``franka_panda.yaml``)."""
    return builtin_gripper("franka_panda")


def robotiq_2f85() -> GripperDescription:
    """The Robotiq 2F-85 (four-bar linkage fingers), from mujoco_menagerie's meshes (``robotiq_2f85.yaml``)."""
    return builtin_gripper("robotiq_2f85")


def umi_gripper() -> GripperDescription:
    """The UMI hand-held gripper (prismatic fingers), from mujoco_menagerie's meshes (``umi_gripper.yaml``)."""
    return builtin_gripper("umi_gripper")
