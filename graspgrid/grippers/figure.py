"""A picture of a gripper description: front (x-z), side (y-z) and isometric views in the hand frame.

Each view draws the collision parts coloured by body (palm, left_finger, right_finger), the
1 mm pads on the open fingers' inner faces, the tool centre point, the closing region the
filter tests for object volume (for linkage fingers: the pads at each point of their recorded
path, the path itself, and the bounding box of the swept pads, which is the closing region) and
the hand frame's axes at its origin (the hand base): +x closing (towards the left finger),
+y, +z approach. All coordinates in metres.

Artists carry a ``gid`` naming what they draw (``part:<name>``, ``pad:left``, ``pad:right``,
``closing_region``, ``tcp``, ``axis:x`` ...), so the figure can be checked. matplotlib's
object API only (no pyplot state): safe to call from any thread.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import FancyArrowPatch, Patch, Polygon, Rectangle

from graspgrid.grippers.description import Box, GripperDescription, Part
from graspgrid.grippers.summary import parts_by_body, tcp

BODY_COLOURS = {"palm": "#8c8c8c", "left_finger": "#4c78a8", "right_finger": "#f58518"}
PAD_COLOUR = "#d62728"
REGION_COLOUR = "#2ca02c"
AXIS_COLOURS = {"x": "#d62728", "y": "#2ca02c", "z": "#1f77b4"}
AXIS_NAMES = {"x": "+x closing", "y": "+y", "z": "+z approach"}
FEATURE_ANGLE = 0.35  # rad: hull edges drawn in the isometric view are creases sharper than this
# ((horizontal, vertical) hand axes, depth axis, the viewer's side along it, title); both right-handed views
VIEWS = {
    "front": ((0, 2), 1, -1.0, "front: x–z plane, seen from −y"),
    "side": ((1, 2), 0, 1.0, "side: y–z plane, seen from +x"),
}


def _hull_2d(points: np.ndarray) -> np.ndarray:
    """(K,2) convex hull outline of (N,2) points, counter-clockwise."""
    from scipy.spatial import ConvexHull

    return points[ConvexHull(points).vertices]


def _feature_edges(part: Part) -> np.ndarray:
    """(E,2,3) edges of the part's hull between faces that are not coplanar (no triangulation diagonals)."""
    import trimesh

    v, f = part.mesh_arrays()
    m = trimesh.Trimesh(v, f, process=False)
    # hulls of curved upstream meshes have many near-coplanar facets: keep only the creases (> 20°)
    sharp = m.face_adjacency_edges[m.face_adjacency_angles > FEATURE_ANGLE]
    return v[sharp]


def _pad_boxes(desc: GripperDescription) -> dict[str, list[Box]]:
    """The pads of each side at every point of the pad path (open first; one pose for prismatic fingers)."""
    out = {}
    for side, sign in (("left", 1.0), ("right", -1.0)):
        pad = desc.pad(side)
        if not desc.pad_path:
            out[side] = [pad]
            continue
        path = np.asarray(desc.pad_path)
        shifts = (path - path[0]) * [sign, 1.0, 1.0]  # the right pad mirrors the left one in x
        out[side] = [Box.from_bounds(f"{side}_pad_{i}", tuple(pad.lo + s), tuple(pad.hi + s)) for i, s in enumerate(shifts)]
    return out


def _axis_length(desc: GripperDescription) -> float:
    """Length [m] of the drawn frame axes: a fifth of the gripper's largest extent, in whole centimetres."""
    lo = np.min([p.lo for p in desc.collision_parts], axis=0)
    hi = np.max([p.hi for p in desc.collision_parts], axis=0)
    return max(0.01, float(np.round(0.2 * (hi - lo).max(), 2)))


def _extent(desc: GripperDescription) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) [m] of everything drawn: the parts, the closing region and the frame axes."""
    tips = np.vstack([np.zeros(3), np.eye(3) * _axis_length(desc)])
    lo = np.min([p.lo for p in desc.collision_parts] + [desc.closing_region.lo, tips.min(0)], axis=0)
    hi = np.max([p.hi for p in desc.collision_parts] + [desc.closing_region.hi, tips.max(0)], axis=0)
    return lo, hi


def _draw_view(ax: Axes, desc: GripperDescription, view: str) -> None:
    (h, v), depth, sign, title = VIEWS[view]
    bodies = parts_by_body(desc)
    # far parts first, so nearer ones are drawn over them
    members = [(p, b) for b, ps in bodies.items() for p in ps]
    ordered = sorted(members, key=lambda pb: sign * float((pb[0].lo[depth] + pb[0].hi[depth]) / 2))
    for part, body in ordered:
        pts = part.mesh_arrays()[0][:, [h, v]]
        ax.add_patch(
            Polygon(
                _hull_2d(pts),
                closed=True,
                facecolor=BODY_COLOURS[body],
                edgecolor="black",
                linewidth=0.6,
                alpha=0.45,
                gid=f"part:{part.name}",
            )
        )
    region = desc.closing_region
    ax.add_patch(
        Rectangle(
            (region.lo[h], region.lo[v]),
            *(region.hi - region.lo)[[h, v]],
            fill=False,
            edgecolor=REGION_COLOUR,
            linestyle="--",
            linewidth=1.4,
            zorder=4,
            gid="closing_region",
        )
    )
    for side, boxes in _pad_boxes(desc).items():
        for i, pad in enumerate(boxes):
            open_pose = i == 0
            ax.add_patch(
                Rectangle(
                    (pad.lo[h], pad.lo[v]),
                    *(pad.hi - pad.lo)[[h, v]],
                    facecolor=PAD_COLOUR if open_pose else "none",
                    edgecolor=PAD_COLOUR,
                    linewidth=1.0 if open_pose else 0.7,
                    linestyle="-" if open_pose else ":",
                    alpha=0.65,
                    zorder=5,
                    gid=f"pad:{side}" if open_pose else f"swept_pad:{side}:{i}",
                )
            )
        if len(boxes) > 1:
            centres = np.array([(b.lo + b.hi) / 2 for b in boxes])
            ax.plot(centres[:, h], centres[:, v], color=PAD_COLOUR, linewidth=0.8, marker=".", zorder=5, gid=f"pad_path:{side}")
    t = tcp(desc)
    ax.plot([t[h]], [t[v]], marker="x", color="black", markersize=8, mew=1.8, zorder=6, gid="tcp")
    ax.annotate(f"TCP, z = {t[2]:.5f}", (t[h], t[v]), xytext=(8, 4), textcoords="offset points", fontsize=8, zorder=6)
    length = _axis_length(desc)
    for axis_index, name in ((h, "xyz"[h]), (v, "xyz"[v])):
        tip = (length, 0.0) if axis_index == h else (0.0, length)
        ax.add_patch(
            FancyArrowPatch(
                (0.0, 0.0),
                tip,
                arrowstyle="-|>",
                mutation_scale=12,
                color=AXIS_COLOURS[name],
                linewidth=1.8,
                zorder=7,
                gid=f"axis:{name}",
            )
        )
        ax.annotate(AXIS_NAMES[name], tip, xytext=(4, 4), textcoords="offset points", color=AXIS_COLOURS[name], fontsize=8, zorder=7)
    ax.plot([0], [0], marker="o", color="black", markersize=4, zorder=7, gid="origin")
    ax.annotate("hand base (0, 0, 0)", (0, 0), xytext=(6, -12), textcoords="offset points", fontsize=8)
    lo, hi = _extent(desc)
    pad_m = 0.01
    ax.set_xlim(lo[h] - pad_m, hi[h] + 2.5 * pad_m)  # room for the axis labels
    ax.set_ylim(lo[v] - pad_m, hi[v] + pad_m)
    ax.set_aspect("equal")
    ax.set_xlabel(f"{'xyz'[h]} [m]")
    ax.set_ylabel(f"{'xyz'[v]} [m]")
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.tick_params(labelsize=8)


def _box_edges(box: Box) -> np.ndarray:
    """(12,2,3) edges of an axis-aligned box."""
    c = box.corners()  # index bits: x (4), y (2), z (1)
    pairs = [(i, i ^ b) for i in range(8) for b in (1, 2, 4) if i < i ^ b]
    return np.array([[c[a], c[b]] for a, b in pairs])


def _draw_isometric(ax, desc: GripperDescription) -> None:
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection  # type: ignore[import-untyped]

    for body, parts in parts_by_body(desc).items():
        for part in parts:
            v, f = part.mesh_arrays()
            ax.add_collection3d(Poly3DCollection(v[f], facecolor=BODY_COLOURS[body], edgecolor="none", alpha=0.22, gid=f"part:{part.name}"))
            ax.add_collection3d(Line3DCollection(_feature_edges(part), colors="black", linewidths=0.4, alpha=0.5, gid=f"edges:{part.name}"))
    for side, boxes in _pad_boxes(desc).items():
        v, f = boxes[0].mesh_arrays()
        ax.add_collection3d(Poly3DCollection(v[f], facecolor=PAD_COLOUR, edgecolor="none", alpha=0.9, gid=f"pad:{side}"))
        if len(boxes) > 1:
            centres = np.array([(b.lo + b.hi) / 2 for b in boxes])
            ax.plot(centres[:, 0], centres[:, 1], centres[:, 2], color=PAD_COLOUR, linewidth=0.8, marker=".", gid=f"pad_path:{side}")
    ax.add_collection3d(
        Line3DCollection(_box_edges(desc.closing_region), colors=REGION_COLOUR, linewidths=1.2, linestyles="--", gid="closing_region")
    )
    t = tcp(desc)
    ax.scatter([t[0]], [t[1]], [t[2]], marker="x", color="black", s=50, gid="tcp")
    length = _axis_length(desc)
    for i, name in enumerate("xyz"):
        d = np.zeros(3)
        d[i] = length
        ax.quiver(0, 0, 0, *d, color=AXIS_COLOURS[name], linewidth=1.8, arrow_length_ratio=0.2, gid=f"axis:{name}")
        ax.text(*(1.15 * d), AXIS_NAMES[name], color=AXIS_COLOURS[name], fontsize=8)
    lo, hi = _extent(desc)
    lo, hi = lo - 0.005, hi + 0.005
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(hi - lo))  # one scale on all three axes
    ax.view_init(elev=22, azim=-58)
    ax.set_xlabel("x [m]", fontsize=8)
    ax.set_ylabel("y [m]", fontsize=8)
    ax.set_zlabel("z [m]", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.set_title("isometric", fontsize=10)


def _legend_handles(desc: GripperDescription) -> list:
    handles: list = []
    for body, parts in parts_by_body(desc).items():
        names = ", ".join(p.name for p in parts)
        handles.append(Patch(facecolor=BODY_COLOURS[body], edgecolor="black", alpha=0.45, label=f"{body}: {names}"))
    handles.append(Patch(facecolor=PAD_COLOUR, label="pads (open)"))
    if desc.pad_path:
        handles.append(Line2D([], [], color=PAD_COLOUR, linestyle=":", marker=".", label="pads along their path (open → closed)"))
        region = "closing region: bounding box of the swept pads"
    else:
        region = "closing region: box between the open pads"
    handles.append(Line2D([], [], color=REGION_COLOUR, linestyle="--", label=region))
    handles.append(Line2D([], [], color="black", marker="x", linestyle="none", label="TCP"))
    return handles


def gripper_figure(desc: GripperDescription, *, title: str | None = None) -> Figure:
    """The figure of ``desc``: axes ``front`` (x-z), ``side`` (y-z), ``isometric`` (3-D), in that order."""
    import mpl_toolkits.mplot3d  # type: ignore[import-untyped]  # noqa: F401  (registers the 3-D projection)

    fig = Figure(figsize=(16, 7.2))
    grid = fig.add_gridspec(1, 3, width_ratios=[1.0, 0.8, 1.25], left=0.04, right=0.99, top=0.86, bottom=0.2, wspace=0.18)
    for i, view in enumerate(VIEWS):
        _draw_view(fig.add_subplot(grid[0, i], label=view), desc, view)
    _draw_isometric(fig.add_subplot(grid[0, 2], projection="3d", label="isometric"), desc)
    cr = desc.closing_region
    fig.suptitle(
        title
        or (
            f"{desc.name}: {desc.kinematics} fingers, max opening {desc.max_opening:.4f} m, "
            f"TCP at z = {desc.tcp_z:.5f} m, fingertips at z = {desc.fingertip_z:.4f} m\n"
            f"closing region x ∈ [{cr.lo[0]:.4f}, {cr.hi[0]:.4f}], y ∈ [{cr.lo[1]:.4f}, {cr.hi[1]:.4f}], "
            f"z ∈ [{cr.lo[2]:.4f}, {cr.hi[2]:.4f}] m; hash {desc.content_hash()}"
        ),
        fontsize=11,
    )
    fig.legend(handles=_legend_handles(desc), loc="lower center", ncol=3, fontsize=9, frameon=False)
    return fig


def write_gripper_figure(desc: GripperDescription, path: str | Path, *, dpi: int = 110) -> Path:
    """Write :func:`gripper_figure` of ``desc`` as a PNG at ``path`` (parent folders created); returns the path."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig = gripper_figure(desc)
    fig.savefig(out, dpi=dpi, format="png")
    return out
