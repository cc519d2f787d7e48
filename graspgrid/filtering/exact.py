"""Feasibility filters: reject grasps that collide with the object or hold nothing.

For each hand pose (hand frame in the object frame) the outcome is

* ``collision`` — some part of the *open* gripper (palm or a finger) intersects the
  object's solid (whatever the closing region holds: collision takes precedence);
* ``empty`` — no collision, and no object volume lies in the closing region (the box
  between the open pads);
* ``feasible`` — neither: the grasp is worth simulating.

"Intersects the solid" is decided exactly:

1. FCL tests the part (a box, or a convex polytope as an FCL ``Convex``) against the
   triangles of the object's BVH (GJK per triangle: a triangle wholly inside the part
   counts). This sees the object's surface only, so in addition
2. a part wholly inside the object (its centre, an interior point, is contained in the
   solid), and
3. an object wholly inside a part (an object vertex lies in the part)
   also count as intersecting.

A vectorised pre-pass avoids FCL where the answer is certain: the object surface is
subdivided until no edge is longer than ``h``; every surface point is then within
``h`` of a subdivision vertex, so a box whose bounding sphere (radius r, centre c)
has no vertex within ``r + h`` of c cannot touch the surface, and containment of c
alone decides it. Containment is only ever asked at points that far from the
surface, where ray-parity tests are unambiguous.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Protocol

import fcl
import numpy as np
import trimesh
from scipy.spatial import cKDTree

from graspgrid.geometry.transforms import quat_to_matrix
from graspgrid.grippers.description import Box, GripperDescription, Part
from graspgrid.objects.mesh import GraspObject


class Outcome(IntEnum):
    FEASIBLE = 0
    EMPTY = 1
    COLLISION = 2


OUTCOME_NAMES = tuple(o.name.lower() for o in Outcome)  # ("feasible", "empty", "collision")


class Classifier(Protocol):
    """What every feasibility filter offers (and what samplers and the pipeline use of one)."""

    def classify(self, positions: np.ndarray, quats: np.ndarray) -> np.ndarray:
        """positions (N,3) [m], quats (N,4) w,x,y,z hand poses in the object frame -> (N,) Outcome codes."""
        ...


SURFACE_SAMPLE_EDGE = 0.004  # m, max edge after subdivision (the h above)


class ObjectScene:
    """The object as FCL and containment see it, shared by every filter of one object.

    ``collides(box, R, centre)`` is the one FCL question the filters ask (a gripper box at a
    pose against the surface triangles), ``contains(points)`` the one containment question
    (points (N,3) in the object frame [m]); ``probe_vertex`` (3,) is the surface point used
    to detect an object wholly inside a box. Build once per object; not thread-safe.
    """

    def __init__(self, obj: GraspObject):
        mesh = obj.mesh
        self.mesh = mesh
        bvh = fcl.BVHModel()
        bvh.beginModel(len(mesh.vertices), len(mesh.faces))
        bvh.addSubModel(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int32))
        bvh.endModel()
        self.object_co = fcl.CollisionObject(bvh, fcl.Transform())
        self.request = fcl.CollisionRequest()
        self.probe_vertex = np.asarray(mesh.vertices[0], np.float64)

    def collides(self, box_co: fcl.CollisionObject, R: np.ndarray, centre: np.ndarray) -> bool:
        """Does the FCL box ``box_co``, rotated by R (3,3) and centred at ``centre`` (3,) [m], touch the surface?"""
        box_co.setTransform(fcl.Transform(R, centre))
        return fcl.collide(box_co, self.object_co, self.request, fcl.CollisionResult()) > 0

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: which points (N,3) [m] lie inside the solid (trimesh's ray-parity test)."""
        lo, hi = self.mesh.bounds
        maybe = np.all((points >= lo) & (points <= hi), axis=1)
        res = np.zeros(len(points), dtype=bool)
        if maybe.any():
            res[maybe] = self.mesh.contains(points[maybe])
        return res


class FeasibilityFilter:
    """Classifies hand poses against one object. Build once per object; not thread-safe.

    ``scene`` is the object's :class:`ObjectScene`; ``part_objects`` / ``region_object`` are
    the FCL boxes of the collision parts and the closing region (public so that faster
    filters ask FCL exactly the same questions).
    """

    def __init__(self, obj: GraspObject, gripper: GripperDescription):
        self.obj = obj
        self.gripper = gripper
        self.scene = ObjectScene(obj)
        mesh = obj.mesh

        v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=SURFACE_SAMPLE_EDGE)
        edges = v[f[:, [1, 2, 0]]] - v[f]
        self._h = float(np.sqrt((edges**2).sum(-1)).max())
        self._tree = cKDTree(v)

        self.region = gripper.closing_region
        self.parts = gripper.collision_parts
        self.region_object = _box_object(self.region)
        self.part_objects = [_box_object(b) for b in self.parts]

    # ------------------------------------------------------------------ api

    def classify(self, positions: np.ndarray, quats: np.ndarray) -> np.ndarray:
        """Outcome per pose.

        positions (N,3) [m] and quats (N,4) (w,x,y,z): hand frame in the object frame.
        Returns (N,) uint8 :class:`Outcome` codes.
        """
        positions = np.asarray(positions, np.float64).reshape(-1, 3)
        R = quat_to_matrix(np.asarray(quats, np.float64).reshape(-1, 4))
        n = len(positions)
        out = np.full(n, Outcome.EMPTY, dtype=np.uint8)
        if n == 0:
            return out
        # Collision takes precedence: a pose that hits the object is `collision` whether
        # or not its closing region holds anything.
        colliding = np.zeros(n, dtype=bool)
        for part, co in zip(self.parts, self.part_objects):
            todo = np.flatnonzero(~colliding)
            if len(todo) == 0:
                break
            colliding[todo] = self._intersects(part, co, positions, R, todo)
        out[colliding] = Outcome.COLLISION
        free = np.flatnonzero(~colliding)
        if len(free):
            holds = self._intersects(self.region, self.region_object, positions, R, free)
            out[free[holds]] = Outcome.FEASIBLE
        return out

    def closing_region_nonempty(self, positions: np.ndarray, quats: np.ndarray) -> np.ndarray:
        """(N,) bool: does object volume lie in the closing region (ignoring collisions)?"""
        positions = np.asarray(positions, np.float64).reshape(-1, 3)
        R = quat_to_matrix(np.asarray(quats, np.float64).reshape(-1, 4))
        return self._intersects(self.region, self.region_object, positions, R, np.arange(len(positions)))

    def classify_matrices(self, T: np.ndarray) -> np.ndarray:
        """Like :meth:`classify` for (N,4,4) hand poses in the object frame."""
        from graspgrid.geometry.transforms import matrices_to_poses

        p, q = matrices_to_poses(np.asarray(T))
        return self.classify(p, q)

    # ------------------------------------------------------------- internals

    def _intersects(self, box: Part, co: fcl.CollisionObject, p: np.ndarray, R: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """(len(idx),) bool: does the part (a box or convex part), at poses idx, intersect the object's solid?"""
        c_local = np.asarray(box.center)
        centers = p[idx] + (R[idx] @ c_local)
        radius = box.bounding_radius
        d, _ = self._tree.query(centers, distance_upper_bound=radius + self._h + 1e-9)
        far = np.isinf(d)  # provably no surface point inside the box's bounding sphere
        result = np.zeros(len(idx), dtype=bool)

        near = np.flatnonzero(~far)
        for j in near:
            i = idx[j]
            result[j] = self.scene.collides(co, R[i], centers[j])

        # No surface contact: the box is wholly inside or wholly outside the solid
        # (or the solid is wholly inside the box).
        free = np.flatnonzero(~result)
        if len(free):
            inside = self.scene.contains(centers[free])
            v_local = np.einsum("nji,nj->ni", R[idx[free]], self.scene.probe_vertex - p[idx[free]])
            swallowed = box.contains(v_local)
            result[free] = inside | swallowed
        return result


def _box_object(part: Part) -> fcl.CollisionObject:
    """The FCL object of a part, in the part's frame: hand-frame axes, origin at ``part.center``."""
    if isinstance(part, Box):
        return fcl.CollisionObject(fcl.Box(*part.size), fcl.Transform())
    v, f = part.mesh_arrays()
    v = v - np.asarray(part.center)
    return fcl.CollisionObject(fcl.Convex(v, len(f), np.hstack([np.full((len(f), 1), 3), f]).ravel()), fcl.Transform())


def outcome_counts(outcomes: np.ndarray) -> dict[str, int]:
    """{"feasible": n, "empty": n, "collision": n} for an array of outcome codes."""
    c = np.bincount(np.asarray(outcomes, np.int64), minlength=len(Outcome))
    return {name: int(c[o]) for o, name in zip(Outcome, OUTCOME_NAMES)}
