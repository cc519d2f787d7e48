"""Feasibility filtering: is a hand pose in collision with the object, empty, or worth simulating?

* :mod:`.exact` — the reference filter (:class:`FeasibilityFilter`): FCL on every pose near
  the surface, plus containment tests. Its :class:`ObjectScene` (the FCL objects) is shared
  by the faster filters below, so they ask FCL exactly the same questions.
* :mod:`.fast` — :class:`FastFeasibilityFilter`: per-orientation bulk certificates for grid
  chunks; the same outcomes as the reference.
* :mod:`.prefilter` — :class:`CertifiedFilter`: vectorised collision certificates for
  scattered (sampler) poses in front of another filter; the same outcomes.
* :mod:`.scattered` — :class:`ScatteredFilter`: per-pose exact certificates (inscribed balls,
  per-triangle hit / clear) for scattered poses, FCL only where they cannot decide; the same outcomes.
* :func:`make_filter` — the one place that picks a filter for a use.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

from graspgrid.errors import SpecError
from graspgrid.filtering.exact import OUTCOME_NAMES, Classifier, FeasibilityFilter, ObjectScene, Outcome, outcome_counts
from graspgrid.grippers.description import GripperDescription
from graspgrid.objects.mesh import GraspObject

if TYPE_CHECKING:
    from graspgrid.filtering.fast import FastFeasibilityFilter
    from graspgrid.filtering.prefilter import CertifiedFilter
    from graspgrid.filtering.scattered import ScatteredFilter

FILTER_KINDS = ("fast", "exact")
PoseLayout = Literal["grid", "scattered"]

__all__ = [
    "FILTER_KINDS",
    "OUTCOME_NAMES",
    "Classifier",
    "FeasibilityFilter",
    "ObjectScene",
    "Outcome",
    "make_filter",
    "outcome_counts",
]


def make_filter(
    obj: GraspObject, gripper: GripperDescription, kind: str = "fast", *, poses: PoseLayout = "grid"
) -> FeasibilityFilter | FastFeasibilityFilter | CertifiedFilter | ScatteredFilter:
    """The feasibility filter for ``obj`` and ``gripper``; every choice gives the reference's outcomes.

    kind : "fast" (certificates, FCL only where they cannot decide) or "exact" (the reference).
    poses : "grid" — chunks of a grid, many positions per orientation (the per-orientation
        certificates of :mod:`.fast` pay off); "scattered" — sampler poses, all different: for
        "fast" the per-pose certificates of :mod:`.scattered` (none of the per-orientation
        machinery is built), for "exact" the inscribed-ball collision certificates of
        :mod:`.prefilter` in front of the reference.
    """
    if kind not in FILTER_KINDS:
        raise SpecError(f"filter kind must be one of {FILTER_KINDS}, got {kind!r}")
    if poses not in ("grid", "scattered"):
        raise SpecError(f"poses must be 'grid' or 'scattered', got {poses!r}")
    if poses == "scattered" and kind == "fast":
        from graspgrid.filtering.scattered import ScatteredFilter

        return ScatteredFilter(obj, gripper)
    inner: FeasibilityFilter | FastFeasibilityFilter
    if kind == "exact":
        inner = FeasibilityFilter(obj, gripper)
    else:
        from graspgrid.filtering.fast import FastFeasibilityFilter

        inner = FastFeasibilityFilter(obj, gripper)
    if poses == "grid":
        return inner
    from graspgrid.filtering.prefilter import CertifiedFilter

    return CertifiedFilter(inner, obj, gripper)
