"""Typed errors, split into the two kinds a job scheduler must tell apart.

* :class:`DeterministicError` — running the same input again gives the same failure
  (a bad mesh, a grid spec out of bounds, a corrupt file). Never retry these: record
  the reason and move on.
* :class:`RetryableError` — the failure depends on the environment (a store that
  timed out, a worker that ran out of memory). Retrying may succeed.

Every error the core raises derives from :class:`GraspGridError`, so callers (the CLI,
the HTTP layer, Ray tasks) can catch one base class and map it to an exit code, an
HTTP 4xx, or a retry decision without inspecting messages.
"""

from __future__ import annotations


class GraspGridError(Exception):
    """Base class of every error raised by graspgrid."""


class DeterministicError(GraspGridError):
    """Retrying cannot help: the input itself is wrong."""


class RetryableError(GraspGridError):
    """Transient failure: the same call may succeed if retried."""


# --- objects (meshes) -------------------------------------------------------------


class MeshError(DeterministicError):
    """A mesh cannot be used as a grasp object. The message names the problem."""


class UnreadableMeshError(MeshError):
    """The file is missing, not a mesh, or in a format trimesh cannot parse."""


class EmptyMeshError(MeshError):
    """The file parsed but holds no triangles."""


class DegenerateMeshError(MeshError):
    """The mesh has no volume (flat, a line, a point) or nested shells."""


class NonClosedMeshError(MeshError):
    """The surface is open or non-manifold and could not be repaired to a closed solid."""


class AbsurdSizeError(MeshError):
    """The object is larger than 1 m or smaller than 5 mm: probably wrong units."""


# --- grids and specs --------------------------------------------------------------


class SpecError(DeterministicError):
    """A grid or simulation spec is out of its documented bounds."""


class GraspSetError(SpecError):
    """An uploaded grasp set is unusable. ``field`` names the file's field (``grasps/transforms``, ``scores``, a
    column) and ``row`` the grasp's row number (None when the fault is not one row's); the message names both."""

    def __init__(self, message: str, *, field: str, row: int | None = None):
        prefix = f"{field}: " if row is None else f"{field}: row {row}: "
        super().__init__(prefix + message)
        self.field = field
        self.row = row


class ChunkRangeError(DeterministicError):
    """A chunk number or grasp id lies outside the grid."""


# --- results ----------------------------------------------------------------------


class ChunkFileError(DeterministicError):
    """A chunk file is unreadable or does not match the chunk it claims to be."""


class StoreUnavailableError(RetryableError):
    """The results store could not be reached or written (I/O error, timeout)."""


# --- simulation -------------------------------------------------------------------


class SimulationDivergedError(DeterministicError):
    """A grasp simulation diverged (NaN, runaway velocity, a MuJoCo warning).

    Deterministic: the same grasp and spec diverge again. The simulator records the
    grasp as ``unstable`` instead of failing its chunk.
    """


# --- job ledger -------------------------------------------------------------------


class LedgerLockedError(DeterministicError):
    """Another live process owns the job ledger (one dispatcher per ledger); the message names its pid."""
