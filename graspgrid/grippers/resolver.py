"""Finding the gripper a spec names: one explicit resolver, handed to whoever needs the geometry.

A spec (grid, simulation, evaluation) names its gripper by a reference and carries the gripper's
content hash; building a spec looks nothing up beyond the built-in table. Code that needs the
description (the filter, the MuJoCo model, the grid's position bounds, exports) asks a
:class:`GripperResolver`, built where the process knows its sources:

* the built-ins (:mod:`graspgrid.grippers.builtins`), always;
* descriptions handed in (``grippers=``; e.g. a gripper file the CLI read), by content hash;
* a store's uploaded grippers (``store=``, anything with ``load_gripper(id) -> description | None``,
  e.g. :class:`graspgrid.io.object_store.ObjectStore`), by content hash.

A worker builds one from the results store it writes to; the controller from its store; a script
that only uses built-ins uses :data:`BUILTIN_GRIPPERS`. There is no process-global registry, so
what a reference resolves to does not depend on what else the process has opened.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable
from typing import Protocol

from graspgrid.errors import SpecError
from graspgrid.grippers.builtins import GRIPPER_ID, builtin_gripper, builtin_names, is_builtin
from graspgrid.grippers.description import GripperDescription

__all__ = ["BUILTIN_GRIPPERS", "GripperResolver", "GripperSource", "gripper_ref_hash"]


class GripperSource(Protocol):
    """Where uploaded grippers are kept, by content-hash id (an ObjectStore)."""

    def load_gripper(self, gripper_id: str) -> GripperDescription | None: ...


def gripper_ref_hash(ref: object, gripper_hash: str = "") -> str:
    """The content hash a spec records for gripper reference ``ref``, with no lookup beyond the built-ins.

    A built-in name: its hash (a given ``gripper_hash`` must equal it). An uploaded gripper's id: the id,
    which is its content hash (a given one must equal it). Anything else (a gripper file's path in a
    stored spec) keeps the given hash, which is required. SpecError naming ``gripper_hash`` or the
    reference otherwise.
    """
    if not isinstance(ref, str) or not ref:
        raise SpecError(f"gripper must be a non-empty name, got {ref!r}")
    if not isinstance(gripper_hash, str) or (gripper_hash and not GRIPPER_ID.match(gripper_hash)):
        raise SpecError(f"gripper_hash must be a 16-hex-digit content hash, got {gripper_hash!r}")
    if is_builtin(ref):
        actual = builtin_gripper(ref).content_hash()
    elif GRIPPER_ID.match(ref):
        actual = ref
    elif gripper_hash:
        return gripper_hash  # e.g. a gripper file named in a stored spec: checked when it is resolved
    else:
        raise SpecError(
            f"unknown gripper {ref!r}; known: {builtin_names()} or an uploaded gripper's id (GET /v1/grippers); "
            "a gripper file is loaded first and named by its id"
        )
    if gripper_hash and gripper_hash != actual:
        raise SpecError(
            f"gripper_hash: {gripper_hash!r} is not the content hash of gripper {ref!r} ({actual!r}): "
            "the spec was made for other geometry (drop gripper_hash to use the gripper as it is now)"
        )
    return actual


class GripperResolver:
    """Gripper reference (+ expected content hash) -> description: built-ins, handed-in ones, a store's.

    Immutable once built (:meth:`with_grippers` returns a new one); descriptions loaded from the
    store are kept (they are frozen and named by their hash, so a kept one is never stale).
    """

    def __init__(self, store: GripperSource | None = None, grippers: Iterable[GripperDescription] = ()):
        self._store = store
        self._known: dict[str, GripperDescription] = {d.content_hash(): d for d in grippers}
        self._loaded: dict[str, GripperDescription] = {}
        self._lock = threading.Lock()

    def __repr__(self) -> str:
        return f"GripperResolver(store={self._store!r}, grippers={sorted(self._known)})"

    def with_grippers(self, *descs: GripperDescription) -> GripperResolver:
        """This resolver plus ``descs`` (resolvable by their content hash)."""
        return GripperResolver(self._store, [*self._known.values(), *descs])

    def resolve(self, ref: str, gripper_hash: str = "") -> GripperDescription:
        """The description ``ref`` names; with ``gripper_hash``, SpecError unless it has that content hash."""
        desc = self._find(ref)
        if gripper_hash and desc.content_hash() != gripper_hash:
            raise SpecError(
                f"gripper {ref!r} here has content hash {desc.content_hash()!r}, not the spec's gripper_hash "
                f"{gripper_hash!r}: the gripper changed since the spec was made (a node with other gripper files?)"
            )
        return desc

    def _find(self, ref: str) -> GripperDescription:
        if not isinstance(ref, str) or not ref:
            raise SpecError(f"gripper must be a non-empty name, got {ref!r}")
        if is_builtin(ref):
            return builtin_gripper(ref)
        hit = self._known.get(ref)
        if hit is None:
            with self._lock:
                hit = self._loaded.get(ref)
        if hit is not None:
            return hit
        if GRIPPER_ID.match(ref) and self._store is not None:
            stored = self._store.load_gripper(ref)
            if stored is not None:
                with self._lock:
                    self._loaded[ref] = stored
                return stored
        where = "this resolver's store" if self._store is not None else "this process (no store was given)"
        raise SpecError(f"unknown gripper {ref!r}: not a built-in ({builtin_names()}) and not an uploaded gripper in {where}")


BUILTIN_GRIPPERS = GripperResolver()  # the built-ins only (scripts, tests, anything without a store)
