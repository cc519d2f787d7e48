"""Grippers as data: the description (:mod:`.description`), gripper files (YAML: :mod:`.schema`, :mod:`.files`),
the built-ins shipped here (:mod:`.builtins`) and the resolver that finds the gripper a spec names (:mod:`.resolver`).

A spec names its gripper by a reference: a built-in name or the content-hash id of an uploaded
gripper (kept in a results store). A gripper file is read at the edge (CLI, upload) into a
:class:`~graspgrid.grippers.description.GripperDescription` and named by its id from then on.
"""

from __future__ import annotations

from graspgrid.grippers.builtins import BUILTIN_FILES, DATA_DIR, GRIPPER_ID, builtin_gripper, builtin_names, is_builtin
from graspgrid.grippers.description import DEFAULT_GRIPPER, GripperDescription
from graspgrid.grippers.files import (
    MAX_FILE_BYTES,
    MAX_YAML_DEPTH,
    MAX_YAML_EVENTS,
    gripper_from_file,
    gripper_from_text,
    gripper_from_upload,
)
from graspgrid.grippers.resolver import BUILTIN_GRIPPERS, GripperResolver, gripper_ref_hash
from graspgrid.grippers.schema import FORMAT, GripperFile

__all__ = [
    "BUILTIN_FILES",
    "BUILTIN_GRIPPERS",
    "DATA_DIR",
    "DEFAULT_GRIPPER",
    "FORMAT",
    "GRIPPER_ID",
    "MAX_FILE_BYTES",
    "MAX_YAML_DEPTH",
    "MAX_YAML_EVENTS",
    "GripperDescription",
    "GripperFile",
    "GripperResolver",
    "builtin_gripper",
    "builtin_names",
    "gripper_from_file",
    "gripper_from_text",
    "gripper_from_upload",
    "gripper_ref_hash",
    "is_builtin",
]
