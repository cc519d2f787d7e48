"""Choosing a few diverse, robust grasps of a job to run on a real robot (Eppner et al. 2019, Sec. 5).

The paper's real-robot experiment picks grasps from the robust set, spread out under ρ,
that the arm can execute with the object resting on a table. Here, for one finished,
simulated grid job and a :class:`SelectionSpec`:

1. **Robust set**: robust_{ε,γ}(R) of the job's successful grasps R
   (:func:`graspgrid.scoring.robustness.robust_reference`, under ρ's weight ω).
2. **Spread**: ``n`` of them by farthest-point sampling under ρ
   (:func:`farthest_point_sampling`): start at the most robust grasp (ties: the lowest
   row), then repeatedly add the grasp farthest (exact ρ, largest minimum distance to the
   ones taken; ties: the lowest row) from those taken. Deterministic.
3. **Support**: with ``support = "stable-pose"`` the object rests in its most probable
   stable pose on the plane z = 0 (``trimesh.poses.compute_stable_poses`` on the object's
   mesh; ties: the first pose trimesh lists), and a grasp is removed when any collision
   part of the open gripper reaches below the plane (:func:`plane_collisions`: a part
   collides iff one of its vertices — box corners or convex-hull vertices, so both part
   kinds work — lies at z < 0 in the resting frame; exact for convex parts against a
   half-space). ``support = "none"`` removes nothing.
4. **Choice**: ``k`` of the survivors, again by farthest-point sampling, starting at the
   most robust survivor.

Errors (SpecError): an empty robust set, k > n, an unknown support mode, a job without
simulation labels, fewer than k survivors. Units: positions [m], quaternions (w, x, y, z)
of the ACRONYM hand frame in the object frame, ρ [rad], ω [rad/m].
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass

import numpy as np
import pyarrow as pa

from graspgrid import validate
from graspgrid.errors import SpecError
from graspgrid.io.chunkio import ChunkMeta, read_chunk
from graspgrid.scoring.metrics import OMEGA, omega_value, rho
from graspgrid.scoring.reference import ReferenceSet, reference_from_chunks

SUPPORT_MODES = ("stable-pose", "none")
MAX_SELECT = 100_000  # farthest-point sampling is O(n · |robust set|)


@dataclass(frozen=True)
class SelectionSpec:
    """robust_eps ε [rad of ρ], gamma γ in [0, 1], n ≤ MAX_SELECT spread grasps, k ≤ n chosen, support mode, ω [rad/m]."""

    robust_eps: float
    gamma: float = 0.5
    n: int = 100
    k: int = 5
    support: str = "stable-pose"
    omega: float = OMEGA

    def __post_init__(self) -> None:
        for name, lo, hi in (("robust_eps", 0.0, 10.0), ("gamma", 0.0, 1.0)):
            object.__setattr__(self, name, validate.number(name, getattr(self, name), lo, hi))
        for name in ("n", "k"):
            object.__setattr__(self, name, validate.integer(name, getattr(self, name), 1, MAX_SELECT))
        if self.k > self.n:
            raise SpecError(f"k = {self.k} chosen grasps is more than the n = {self.n} spread grasps they come from")
        if self.support not in SUPPORT_MODES:
            raise SpecError(f"unknown support mode {self.support!r}: one of {', '.join(SUPPORT_MODES)}")
        object.__setattr__(self, "omega", omega_value(self.omega))

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class JobGrasps:
    """A job's successful grasps: ``reference`` (R) and ``rows`` (its chunk-schema rows, row i = reference row i)."""

    reference: ReferenceSet
    rows: pa.Table


def job_grasps(chunks: Iterable[tuple[object, pa.Table, ChunkMeta]], where: str) -> JobGrasps:
    """The successful grasps of a job's chunks (label, table, metadata), with their full rows.

    SpecError when the chunks carry no simulation labels (R would be the feasible set).
    """
    kept: list[pa.Table] = []

    def tee() -> Iterator[tuple[object, pa.Table, ChunkMeta]]:
        for f, table, meta in chunks:
            feas = np.asarray(table.column("outcome").to_pylist(), dtype=object) == "feasible"
            if meta.simulation_spec is not None:  # the same rows reference_from_chunks keeps
                held = np.asarray(table.column("object_in_gripper").to_pylist(), dtype=object)
                kept.append(table.filter(pa.array(feas & (held == True))))  # noqa: E712 - nulls are no successes
            yield f, table, meta

    ref = reference_from_chunks(tee(), where)
    if ref.labels != "simulated":
        raise SpecError(f"{where} has no simulation labels: grasp selection needs a simulated job's successes")
    return JobGrasps(ref, pa.concat_tables(kept))


def manifest_chunks(manifest: dict, read_bytes: Callable[[str], bytes]) -> Iterator[tuple[str, pa.Table, ChunkMeta]]:
    """(relpath, table, metadata) of every chunk of a job manifest, read with ``read_bytes(relpath)``."""
    for c in manifest["chunks"]:
        table, meta = read_chunk(pa.BufferReader(read_bytes(c["relpath"])))
        yield c["relpath"], table, meta


# ------------------------------------------------------------------ geometry


def farthest_point_sampling(t: np.ndarray, q: np.ndarray, n: int, start: int, *, omega: float = OMEGA) -> tuple[np.ndarray, np.ndarray]:
    """Greedy farthest-point order under exact ρ: (indices (min(n, N),), ρ [rad] of each to those before it).

    t (N,3) [m], q (N,4); ``start`` is taken first (its distance is inf). Each step scores
    ρ from the newest pick to every pose: O(n · N) time, O(N) memory.
    """
    t, q = np.asarray(t, np.float64).reshape(-1, 3), np.asarray(q, np.float64).reshape(-1, 4)
    m = min(int(n), len(t))
    picks, gaps = np.empty(m, np.int64), np.empty(m)
    if m == 0:
        return picks, gaps
    dmin = np.full(len(t), np.inf)
    j = int(start)
    for i in range(m):
        picks[i], gaps[i] = j, dmin[j]
        dmin = np.minimum(dmin, rho(t, q, t[j], q[j], omega=omega))
        dmin[picks[: i + 1]] = -1.0  # never again
        j = int(np.argmax(dmin))  # first of ties
    return picks, gaps


def stable_pose(mesh) -> tuple[np.ndarray, float]:
    """(T (4,4) object -> resting frame, probability) of the mesh's most probable stable pose on z = 0."""
    import trimesh

    transforms, probs = trimesh.poses.compute_stable_poses(mesh)
    if len(probs) == 0:
        raise SpecError("the object has no stable pose on a plane (trimesh found none)")
    i = int(np.argmax(probs))
    return np.asarray(transforms[i], np.float64), float(probs[i])


def part_vertices(part) -> np.ndarray:
    """(V,3) [m] points whose hull is the part in the hand frame: a convex part's vertices, a box's corners."""
    if hasattr(part, "mesh_arrays"):
        return np.asarray(part.mesh_arrays()[0], np.float64)
    return np.asarray(part.corners(), np.float64)


def plane_collisions(hand_poses: np.ndarray, rest: np.ndarray, gripper) -> np.ndarray:
    """(M,) bool: the open gripper at hand pose (M,4,4) (in the object frame) reaches below z = 0 of ``rest``.

    rest (4,4): object frame -> resting frame (the plane is z = 0 there, the object above it).
    """
    T = np.asarray(rest, np.float64) @ np.asarray(hand_poses, np.float64).reshape(-1, 4, 4)
    hit = np.zeros(len(T), bool)
    for part in gripper.collision_parts:
        v = part_vertices(part)
        z = np.einsum("mj,vj->mv", T[:, 2, :3], v) + T[:, 2, 3:4]  # z of every vertex in the resting frame
        hit |= (z < 0.0).any(axis=1)
    return hit


def min_pairwise_rho(t: np.ndarray, q: np.ndarray, *, omega: float = OMEGA) -> np.ndarray:
    """(N,) ρ [rad] from each pose to the nearest other one (inf for a single pose)."""
    t, q = np.asarray(t, np.float64).reshape(-1, 3), np.asarray(q, np.float64).reshape(-1, 4)
    D = rho(t[:, None], q[:, None], t[None], q[None], omega=omega)
    np.fill_diagonal(D, np.inf)
    return D.min(axis=1) if len(t) else np.zeros(0)


# ------------------------------------------------------------------ selection


@dataclass
class Selection:
    """The chosen grasps and how they were found (indices are rows of the job's successful grasps)."""

    spec: SelectionSpec
    chosen: np.ndarray  # (k,) rows of JobGrasps.rows, in choice order
    robustness: np.ndarray  # (k,) robust_ε of each chosen grasp
    nearest_chosen: np.ndarray  # (k,) ρ [rad] to the nearest other chosen grasp
    spread: np.ndarray  # (n',) rows of the farthest-point spread of the robust set
    spread_collides: np.ndarray  # (n',) bool: removed by the support plane
    positions: np.ndarray  # (k,3) [m]
    quats: np.ndarray  # (k,4)
    rest: np.ndarray | None  # (4,4) object -> resting frame; None without support
    rest_probability: float | None
    robust_set_size: int
    references: int

    def summary(self) -> dict:
        """JSON-able figures (no poses)."""
        finite = self.nearest_chosen[np.isfinite(self.nearest_chosen)]
        return {
            "selection": self.spec.to_dict(),
            "references": self.references,
            "robust_set": self.robust_set_size,
            "spread": int(len(self.spread)),
            "spread_colliding": int(self.spread_collides.sum()),
            "chosen": int(len(self.chosen)),
            "min_pairwise_rho": float(finite.min()) if len(finite) else None,
            "rest_pose": None if self.rest is None else self.rest.tolist(),
            "rest_probability": self.rest_probability,
        }


def select_grasps(grasps: JobGrasps, mesh, gripper, spec: SelectionSpec) -> Selection:
    """Steps 1-4 of the module docstring on a job's successful grasps; ``mesh`` a trimesh of the object."""
    from graspgrid.scoring.robustness import robust_reference

    ref = grasps.reference
    pos, quat, members, rob = robust_reference(
        ref.spec.step, ref.spec.orientations(), ref.orientation, ref.ijk, spec.robust_eps, spec.gamma, omega=spec.omega
    )
    if len(members) == 0:
        raise SpecError(
            f"the robust set robust_(eps={spec.robust_eps:g}, gamma={spec.gamma:g}) of the job's "
            f"{len(ref):,} successful grasps is empty: lower gamma or change robust eps"
        )
    start = int(np.argmax(rob))  # the most robust (first of ties)
    spread, _ = farthest_point_sampling(pos, quat, spec.n, start, omega=spec.omega)
    rest = prob = None
    collides = np.zeros(len(spread), bool)
    if spec.support == "stable-pose":
        from graspgrid.geometry.transforms import poses_to_matrices

        rest, prob = stable_pose(mesh)
        collides = plane_collisions(poses_to_matrices(pos[spread], quat[spread]), rest, gripper)
    alive = spread[~collides]
    if len(alive) < spec.k:
        raise SpecError(
            f"only {len(alive)} of the {len(spread)} spread robust grasps clear the support plane, "
            f"fewer than k = {spec.k}: raise n or lower k"
        )
    first = int(np.argmax(rob[alive]))
    order, _ = farthest_point_sampling(pos[alive], quat[alive], spec.k, first, omega=spec.omega)
    pick = alive[order]  # indices into the robust set
    return Selection(
        spec=spec,
        chosen=members[pick],
        robustness=rob[pick],
        nearest_chosen=min_pairwise_rho(pos[pick], quat[pick], omega=spec.omega),
        spread=members[spread],
        spread_collides=collides,
        positions=pos[pick],
        quats=quat[pick],
        rest=rest,
        rest_probability=prob,
        robust_set_size=int(len(members)),
        references=len(ref),
    )


# ------------------------------------------------------------------ outputs

POSES_FILE, ACRONYM_FILE, PLOT_FILE = "selection.parquet", "selection.h5", "selection.png"


def selection_table(sel: Selection, grasps: JobGrasps) -> pa.Table:
    """The chosen rows in the chunk schema (pose columns, labels) plus ``rank``, ``robustness`` and
    ``rho_to_nearest_chosen`` [rad] (NaN for a single grasp); the spec in the ``graspgrid.scoring.selection`` metadata."""
    import json

    t = grasps.rows.take(pa.array(sel.chosen))
    near = np.where(np.isfinite(sel.nearest_chosen), sel.nearest_chosen, np.nan)
    t = t.append_column("rank", pa.array(np.arange(len(sel.chosen)), pa.int64()))
    t = t.append_column("robustness", pa.array(sel.robustness, pa.float64()))
    t = t.append_column("rho_to_nearest_chosen", pa.array(near, pa.float64()))
    meta = {
        b"graspgrid.scoring.selection": json.dumps(sel.summary(), sort_keys=True).encode(),
        b"graspgrid.units": b'"m; quaternions w,x,y,z; ACRONYM hand frame in the object frame; rho [rad]"',
    }
    return t.replace_schema_metadata(meta)


def write_selection(
    out_dir, sel: Selection, grasps: JobGrasps, obj, gripper, *, simulation_spec: dict, grid_spec: dict, job_id: str
) -> dict:
    """Write the selection into ``out_dir``: Parquet poses, ACRONYM h5 (:mod:`graspgrid.io.export`), PNG; -> paths."""
    from pathlib import Path

    import pyarrow.fs as pafs
    import pyarrow.parquet as pq

    from graspgrid.io.export import ExportObject, chunk_dataset, export_grasps

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    poses = out / POSES_FILE
    pq.write_table(selection_table(sel, grasps), poses)
    h5 = out / ACRONYM_FILE
    export_grasps(
        chunk_dataset(pafs.LocalFileSystem(), [str(poses.resolve())]),
        "acronym",
        h5,
        ExportObject.from_object(obj, simulation_spec),
        simulation_spec=simulation_spec,
        grid_spec=grid_spec,
        job_id=job_id,
        overwrite=True,
    )
    png = out / PLOT_FILE
    plot_selection(png, obj.mesh, sel, gripper)
    return {"poses": str(poses), "acronym": str(h5), "plot": str(png)}


def gripper_lines(gripper) -> np.ndarray:
    """(S,2,3) line segments [m] of the open gripper in the hand frame: stem, bridge, two fingers."""
    x = gripper.max_opening / 2
    base = float(min(gripper.left_finger.lo[2], gripper.right_finger.lo[2]))
    tip = gripper.fingertip_z
    return np.array(
        [[[0, 0, 0], [0, 0, base]], [[-x, 0, base], [x, 0, base]], [[x, 0, base], [x, 0, tip]], [[-x, 0, base], [-x, 0, tip]]], np.float64
    )


def plot_selection(path, mesh, sel: Selection, gripper) -> None:
    """PNG: the object (in its resting pose on the plane, when there is one) and the chosen grasps as lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection  # type: ignore[import-untyped]

    from graspgrid.geometry.transforms import poses_to_matrices

    rest = np.eye(4) if sel.rest is None else sel.rest
    v = np.asarray(mesh.vertices) @ rest[:3, :3].T + rest[:3, 3]
    faces = np.asarray(mesh.faces)
    if len(faces) > 4000:  # enough to see the shape
        faces = faces[np.linspace(0, len(faces) - 1, 4000).astype(int)]
    T = rest @ poses_to_matrices(sel.positions, sel.quats)
    seg = gripper_lines(gripper)
    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    ax.add_collection3d(Poly3DCollection(v[faces], facecolor="0.7", edgecolor="none", alpha=0.6))
    colors = plt.cm.tab10(np.arange(len(T)) % 10)
    parts = [v]
    for i, Ti in enumerate(T):
        s = seg @ Ti[:3, :3].T + Ti[:3, 3]
        ax.add_collection3d(Line3DCollection(s, colors=[colors[i]], linewidths=2, label=f"grasp {i}"))
        parts.append(s.reshape(-1, 3))
    pts = np.concatenate(parts)
    lo, hi = pts.min(0), pts.max(0)
    c, r = (lo + hi) / 2, (hi - lo).max() / 2 * 1.1
    if sel.rest is not None:  # the support plane z = 0
        gx, gy = np.meshgrid([c[0] - r, c[0] + r], [c[1] - r, c[1] + r])
        ax.plot_surface(gx, gy, np.zeros_like(gx), color="tan", alpha=0.3)
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(min(c[2] - r, 0.0) if sel.rest is not None else c[2] - r, c[2] + r)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(
        f"{len(T)} grasps, robust_(eps={sel.spec.robust_eps:.3g}, gamma={sel.spec.gamma:g}), support: {sel.spec.support}", fontsize=9
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
