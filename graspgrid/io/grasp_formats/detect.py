"""Which format a grasp file is, from its bytes: HDF5, Parquet, npy and zip signatures, an npy's shape, an npz's
member names, JSON / Isaac YAML text; the file name's suffix only as a hint for text."""

from __future__ import annotations

import io

from graspgrid.errors import GraspSetError
from graspgrid.io.grasp_formats.containers import npy_header, open_zip
from graspgrid.io.grasp_formats.grasp_set import FORMATS
from graspgrid.io.grasp_formats.graspnet import GRASPNET_COLUMNS

_MAGIC = {b"\x89HDF\r\n\x1a\n": "acronym_h5", b"PAR1": "parquet", b"\x93NUMPY": "npy", b"PK\x03\x04": "npz"}


def detect_format(data: bytes, filename: str | None = None) -> str:
    """The format of ``data`` (one of :data:`FORMATS`) from its content; GraspSetError (field ``format``) if unknown."""
    for magic, fmt in _MAGIC.items():
        if data.startswith(magic):
            if fmt == "npy":
                shape = npy_header(io.BytesIO(data), "file")[0]
                return "graspnet" if len(shape) == 2 and shape[1] == GRASPNET_COLUMNS else "npy"
            if fmt == "npz":
                names = set(open_zip(data).namelist())
                if "pred_grasps_cam.npy" in names:
                    return "contact_graspnet"
                if "transforms.npy" in names:
                    return "npz"
                raise GraspSetError(
                    f"a zip/npz without transforms.npy or pred_grasps_cam.npy (members {sorted(names)[:8]})", field="format"
                )
            return fmt
    head = data[:4096].lstrip()
    if head[:1] == b"{" or (filename or "").lower().endswith(".json"):
        return "graspgen"
    if b"isaac_grasp" in head or (filename or "").lower().endswith((".yml", ".yaml")):
        return "graspgen"
    raise GraspSetError(f"unrecognised file (not one of {', '.join(FORMATS)}): name the format", field="format")
