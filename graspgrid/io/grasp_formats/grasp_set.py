"""The grasp-set value and the format names: :class:`GraspSet` (validated poses and scores) and :data:`FORMATS`."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

FORMATS: tuple[str, ...] = ("acronym_h5", "graspgen", "npz", "parquet", "npy", "graspnet", "contact_graspnet")
SUFFIXES = {"acronym_h5": ".h5", "graspgen": ".json", "npz": ".npz", "parquet": ".parquet", "npy": ".npy", "graspnet": ".npy"}


@dataclass(frozen=True, eq=False)
class GraspSet:
    """A validated grasp set: ``poses`` (N,4,4) float64 hand poses (ACRONYM frame of the reference's gripper) in the
    object frame [m]; ``scores`` (N,) float64 or None; the ``format`` it was read from; a ``name``."""

    poses: np.ndarray
    scores: np.ndarray | None
    format: str
    name: str

    def __len__(self) -> int:
        return len(self.poses)

    def content_hash(self) -> str:
        """sha256 (16 hex digits) over the poses' and the scores' float64 bytes."""
        h = hashlib.sha256(np.ascontiguousarray(self.poses, np.float64).tobytes())
        if self.scores is not None:
            h.update(b"scores")
            h.update(np.ascontiguousarray(self.scores, np.float64).tobytes())
        return h.hexdigest()[:16]
