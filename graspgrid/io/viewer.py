"""What the grasp viewers draw: an object mesh and a set of grasps as a JSON-ready payload, a GLB
scene, and one self-contained HTML page.

The dashboard (``/ui``), ``graspgrid view`` and the GLB export share these payloads:

* mesh: ``{"vertices": [x0, y0, z0, x1, ...] (m, 6 decimals), "faces": [i0, j0, k0, ...], "bounds": [[lo], [hi]]}``
* grasps: ``{"total", "shown", "counts": {label: n}, "label_names", "colors", "positions": [x, y, z, ...] (m),
  "quaternions": [w, x, y, z, ...], "labels": [code, ...], "marker_segments": [x, y, z, ...]}`` where ``code`` indexes ``label_names``;
  ``total`` and ``counts`` describe the whole set, the arrays only the ``shown`` subsample;
  ``marker_segments`` are the marker's line segments (pairs of points [m] in the hand frame).

Labels (:data:`LABELS`): ``success`` (simulated, the object stayed in the gripper), ``failure``
(simulated, it did not), ``unstable`` (the simulation diverged), ``unsimulated`` (a feasible
pose with no simulation), ``missed`` (a reference grasp an evaluation's samples did not cover).

Markers: the gripper drawn as line segments in the ACRONYM hand frame (origin at the hand base,
approach +z, fingers along ±x), from :func:`graspgrid.grippers.description.franka_panda`: a stem from the
origin to the finger bases, a bar across, the two open fingers to their tips, and a tick at
each pad's centre (the TCP, z = 0.1034 m).
"""

from __future__ import annotations

import io
import json

import numpy as np
import pyarrow as pa

from graspgrid.grippers.builtins import franka_panda

LABELS = ("success", "failure", "unstable", "unsimulated", "missed")
LABEL_CODE = {name: i for i, name in enumerate(LABELS)}
# Colour-blind-safe-ish and distinct on the light background of the viewers.
LABEL_COLORS = {"success": "#1a9850", "failure": "#d73027", "unstable": "#e08214", "unsimulated": "#4575b4", "missed": "#7b3294"}
DEFAULT_MAX = 500
SUBSAMPLE_SEED = 0
POSE_COLUMNS = ("position_x", "position_y", "position_z", "quat_w", "quat_x", "quat_y", "quat_z")


def gripper_segments() -> np.ndarray:
    """(S, 2, 3) float64 line segments [m] of the open gripper marker in the hand frame."""
    g = franka_panda()
    x = g.max_opening / 2  # inner face of each open finger
    z0, z1, tcp = float(g.left_finger.lo[2]), g.fingertip_z, g.tcp_z
    tick = 0.008
    return np.array(
        [
            [[0, 0, 0], [0, 0, z0]],  # stem along the approach axis
            [[-x, 0, z0], [x, 0, z0]],  # bar between the finger bases
            [[x, 0, z0], [x, 0, z1]],  # left finger (+x)
            [[-x, 0, z0], [-x, 0, z1]],  # right finger (-x)
            [[x, 0, tcp], [x - tick, 0, tcp]],  # pad centres (TCP height)
            [[-x, 0, tcp], [-x + tick, 0, tcp]],
        ],
        dtype=np.float64,
    )


def subsample_indices(n: int, max_n: int | None) -> np.ndarray:
    """Sorted indices of at most ``max_n`` of ``n`` items; the same for the same (n, max_n)."""
    if max_n is None or n <= max_n:
        return np.arange(n, dtype=np.int64)
    rng = np.random.default_rng(SUBSAMPLE_SEED)
    return np.sort(rng.choice(n, size=max(int(max_n), 0), replace=False)).astype(np.int64)


def label_codes(table: pa.Table, default: str = "unsimulated") -> np.ndarray:
    """(N,) uint8 codes into :data:`LABELS` for the rows of a chunk-schema table.

    Rows without a simulation (no ``sim_status`` column, or a null there) get ``default``.
    """
    n = table.num_rows
    codes = np.full(n, LABEL_CODE[default], dtype=np.uint8)
    if "sim_status" not in table.column_names or n == 0:
        return codes
    status = table.column("sim_status").to_numpy(zero_copy_only=False)
    held = (
        table.column("object_in_gripper").fill_null(False).to_numpy(zero_copy_only=False).astype(bool)
        if "object_in_gripper" in table.column_names
        else np.zeros(n, bool)
    )
    simulated = np.array([s is not None for s in status], dtype=bool)
    unstable = np.array([s == "unstable" for s in status], dtype=bool)
    codes[simulated & held] = LABEL_CODE["success"]
    codes[simulated & ~held] = LABEL_CODE["failure"]
    codes[unstable] = LABEL_CODE["unstable"]
    return codes


def grasp_payload(
    positions: np.ndarray,
    quats: np.ndarray,
    codes: np.ndarray,
    *,
    max_n: int | None = DEFAULT_MAX,
    total: int | None = None,
    counts: dict[str, int] | None = None,
) -> dict:
    """The grasps payload (see the module docstring) of (N,3) positions [m], (N,4) quats w,x,y,z, (N,) codes.

    At most ``max_n`` grasps are kept (a deterministic subsample). ``total``/``counts`` describe
    the whole set when the arrays are already a subsample of it (default: the arrays themselves).
    """
    positions = np.asarray(positions, np.float64).reshape(-1, 3)
    quats = np.asarray(quats, np.float64).reshape(-1, 4)
    codes = np.asarray(codes, np.uint8).reshape(-1)
    if counts is None:
        counts = {name: int((codes == i).sum()) for i, name in enumerate(LABELS)}
    keep = subsample_indices(len(positions), max_n)
    return {
        "total": int(len(positions) if total is None else total),
        "shown": int(len(keep)),
        "counts": {k: int(v) for k, v in counts.items()},
        "label_names": list(LABELS),
        "colors": [LABEL_COLORS[name] for name in LABELS],
        "positions": np.round(positions[keep], 6).reshape(-1).tolist(),
        "quaternions": np.round(quats[keep], 7).reshape(-1).tolist(),
        "labels": codes[keep].astype(int).tolist(),
        "marker_segments": gripper_segments().reshape(-1).tolist(),
    }


def table_payload(table: pa.Table, *, max_n: int | None = DEFAULT_MAX, successes_only: bool = False, default: str = "unsimulated") -> dict:
    """The grasps payload of a chunk-schema (or any pose) table; ``successes_only`` keeps label ``success``."""
    codes = label_codes(table, default)
    if successes_only:
        keep = codes == LABEL_CODE["success"]
        table, codes = table.filter(pa.array(keep)), codes[keep]
    p = np.stack([table.column(c).to_numpy(zero_copy_only=False) for c in POSE_COLUMNS[:3]], 1) if table.num_rows else np.zeros((0, 3))
    q = np.stack([table.column(c).to_numpy(zero_copy_only=False) for c in POSE_COLUMNS[3:]], 1) if table.num_rows else np.zeros((0, 4))
    return grasp_payload(p, q, codes, max_n=max_n)


def dataset_payload(dataset, *, max_n: int | None = DEFAULT_MAX, successes_only: bool = False) -> dict:
    """The grasps payload of a ``pyarrow.dataset.Dataset`` of chunk files, read in batches.

    Counts cover every row; only the subsample's rows are kept in memory, so a job of any
    size costs one pass over its pose and label columns.
    """
    import pyarrow.dataset as ds

    names = dataset.schema.names
    cols = [c for c in POSE_COLUMNS + ("sim_status", "object_in_gripper") if c in names]
    held = successes_only and "object_in_gripper" in names
    flt = ds.field("object_in_gripper") & (ds.field("sim_status") == "ok") if held else None
    if successes_only and flt is None:
        return grasp_payload(np.zeros((0, 3)), np.zeros((0, 4)), np.zeros(0, np.uint8), max_n=max_n)
    total = dataset.count_rows(filter=flt)
    keep = subsample_indices(total, max_n)
    counts = np.zeros(len(LABELS), np.int64)
    parts, start = [], 0
    for batch in dataset.to_batches(columns=cols, filter=flt, batch_size=1 << 16):
        t = pa.Table.from_batches([batch])
        codes = label_codes(t)
        counts += np.bincount(codes, minlength=len(LABELS))
        lo, hi = np.searchsorted(keep, [start, start + t.num_rows])
        if hi > lo:
            sel = keep[lo:hi] - start
            parts.append((t.take(pa.array(sel)), codes[sel]))
        start += t.num_rows
    if parts:
        sub = pa.concat_tables([t for t, _ in parts])
        codes = np.concatenate([c for _, c in parts])
        p = np.stack([sub.column(c).to_numpy(zero_copy_only=False) for c in POSE_COLUMNS[:3]], 1)
        q = np.stack([sub.column(c).to_numpy(zero_copy_only=False) for c in POSE_COLUMNS[3:]], 1)
    else:
        p, q, codes = np.zeros((0, 3)), np.zeros((0, 4)), np.zeros(0, np.uint8)
    return grasp_payload(p, q, codes, max_n=None, total=total, counts={name: int(counts[i]) for i, name in enumerate(LABELS)})


def mesh_payload(vertices: np.ndarray, faces: np.ndarray) -> dict:
    """The mesh payload of (V,3) vertices [m] and (F,3) triangle indices."""
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    return {
        "vertices": np.round(v, 6).reshape(-1).tolist(),
        "faces": f.reshape(-1).tolist(),
        "bounds": [v.min(0).tolist(), v.max(0).tolist()] if len(v) else [[0, 0, 0], [0, 0, 0]],
    }


def _marker_mesh(transform: np.ndarray, color: str, thickness: float):
    """One gripper marker as a single trimesh of thin boxes along :func:`gripper_segments`, posed and coloured."""
    import trimesh

    verts: list[np.ndarray] = []
    faces: list[np.ndarray] = []
    offset = 0
    for a, b in gripper_segments():
        d = b - a
        axis = int(np.argmax(np.abs(d)))  # every segment is axis-aligned in the hand frame
        extents = np.full(3, thickness)
        extents[axis] = float(np.linalg.norm(d)) + thickness
        box = trimesh.creation.box(extents=extents)
        faces.append(np.asarray(box.faces) + offset)
        verts.append(np.asarray(box.vertices) + (a + b) / 2)
        offset += len(box.vertices)
    v = np.concatenate(verts) @ transform[:3, :3].T + transform[:3, 3]
    f = np.concatenate(faces)
    rgba = np.array([int(color[i : i + 2], 16) for i in (1, 3, 5)] + [255], np.uint8)
    return trimesh.Trimesh(v, f, face_colors=np.tile(rgba, (len(f), 1)), process=False)


def glb_scene(mesh: dict, grasps: dict, *, thickness: float = 0.002) -> bytes:
    """A binary glTF scene: geometry ``object`` plus one geometry ``marker_<i>`` per shown grasp (thin boxes)."""
    import trimesh

    from graspgrid.geometry.transforms import poses_to_matrices

    scene = trimesh.Scene()
    f = np.reshape(mesh["faces"], (-1, 3))
    grey = np.tile(np.array([176, 184, 194, 255], np.uint8), (len(f), 1))
    obj = trimesh.Trimesh(np.reshape(mesh["vertices"], (-1, 3)), f, face_colors=grey, process=False)
    scene.add_geometry(obj, geom_name="object", node_name="object")
    p = np.reshape(grasps["positions"], (-1, 3))
    q = np.reshape(grasps["quaternions"], (-1, 4))
    if len(p):
        T = poses_to_matrices(p, q)
        for i, (Ti, code) in enumerate(zip(T, grasps["labels"])):
            color = grasps["colors"][code]
            name = f"marker_{i:06d}_{grasps['label_names'][code]}"
            scene.add_geometry(_marker_mesh(Ti, color, thickness), geom_name=name, node_name=name)
    buf = io.BytesIO()
    scene.export(buf, file_type="glb")
    return buf.getvalue()


def _embed(text: str) -> str:
    """Script text safe inside a ``<script>`` element (``</script`` cannot end it early)."""
    return text.replace("</script", "<\\/script").replace("</SCRIPT", "<\\/SCRIPT")


def standalone_html(payload: dict, *, three_js: str, viewer_js: str, title: str = "graspgrid view") -> str:
    """One self-contained HTML page: three.js and the viewer module inlined, ``payload`` ({"mesh", "grasps",
    "title"}) inlined as JSON. It loads nothing from anywhere: the two modules are imported from Blob URLs made
    from the page's own text."""
    data = json.dumps({**payload, "title": title}, separators=(",", ":")).replace("</", "<\\/")
    esc = title.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{esc}</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>
html,body{{margin:0;height:100%;font:14px system-ui,sans-serif;color:#1b1f24;background:#f4f6f8}}
#bar{{padding:6px 10px;border-bottom:1px solid #c9d1d9;display:flex;gap:12px;align-items:center;flex-wrap:wrap}}
#view{{position:absolute;top:42px;left:0;right:0;bottom:0}}
.swatch{{display:inline-block;width:10px;height:10px;margin-right:4px;border:1px solid #555}}
</style></head>
<body>
<div id="bar"><strong>{esc}</strong> <span id="summary" data-testid="grasp-count"></span> <span id="legend"></span></div>
<div id="view" role="img" aria-label="3D view of the object and its grasps"></div>
<script type="text/plain" id="three-src">{_embed(three_js)}</script>
<script type="text/plain" id="viewer-src">{_embed(viewer_js)}</script>
<script type="application/json" id="grasp-data">{data}</script>
<script type="module">
const blobUrl = id => URL.createObjectURL(new Blob([document.getElementById(id).textContent], {{type: "text/javascript"}}));
const THREE = await import(blobUrl("three-src"));
const viewerModule = await import(blobUrl("viewer-src"));
const data = JSON.parse(document.getElementById("grasp-data").textContent);
viewerModule.mountStandalone(THREE, document, data);
</script>
</body></html>
"""
