"""Write the two uploaded grasp sets of the benchmark example (docs/benchmark_example/README.md), deterministic seeds.

Both sets are written in a camera frame (as GraspNet and Contact-GraspNet predict them) with one camera pose,
``camera_to_object.npy`` (4,4) [m]: 0.6 m from the object, looking at it from above and the side.

* ``zhou_graspnet.npy`` — graspnetAPI's 17-column GraspGroup array (score, width, height, depth, rotation,
  translation, object id) of ``graspgrid sample --sampler zhou`` draws (``--draws``, an (N,4,4) .npy in the Panda
  hand frame, object frame); no scores (NaN).
* ``noisy_cgn.npz`` — a Contact-GraspNet ``inference.py`` npz (``pred_grasps_cam``, ``scores``) of ``--n``
  reference successes (drawn from the reference job's dataset) perturbed by Gaussian noise, σ = ``--sigma-mm`` mm
  along each axis and a rotation about a random axis by an angle of σ = ``--sigma-deg`` degrees; score
  exp(-½((|dp|/σ_p)² + (angle/σ_r)²)), so the least-perturbed grasps rank first (top-k curves).

Usage: ``python docs/benchmark_example/make_grasp_sets.py --store S --reference JOB --draws zhou.npy --out DIR``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from graspgrid.geometry.transforms import poses_to_matrices
from graspgrid.grippers.builtins import builtin_gripper
from graspgrid.io.grasp_formats import GraspSet, read_grasp_set, write_grasp_set
from graspgrid.io.results_store import ResultsStore
from graspgrid.scoring.reference import load_reference


def camera_to_object() -> np.ndarray:
    """A camera 0.6 m from the object's origin, 40° above its xy plane, optical axis (+z) at the origin."""
    eye = 0.6 * np.array(
        [np.cos(np.radians(40)) * np.cos(np.radians(30)), np.cos(np.radians(40)) * np.sin(np.radians(30)), np.sin(np.radians(40))]
    )
    z = -eye / np.linalg.norm(eye)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    C = np.eye(4)
    C[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    C[:3, 3] = eye
    return C


def noisy(T: np.ndarray, sigma_m: float, sigma_rad: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(poses ``T`` (N,4,4) perturbed in position and orientation, scores (N,) in (0, 1])."""
    dp = rng.normal(0.0, sigma_m, (len(T), 3))
    axis = rng.normal(size=(len(T), 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = np.abs(rng.normal(0.0, sigma_rad, len(T)))
    out = T.copy()
    out[:, :3, :3] = Rotation.from_rotvec(axis * angle[:, None]).as_matrix() @ T[:, :3, :3]  # about the hand's origin
    out[:, :3, 3] += dp
    score = np.exp(-0.5 * ((np.linalg.norm(dp, axis=1) / sigma_m) ** 2 + (angle / sigma_rad) ** 2))
    return out, score


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--store", required=True)
    p.add_argument("--reference", required=True, help="the succeeded reference grid job")
    p.add_argument("--draws", required=True, help="(N,4,4) .npy of `graspgrid sample` draws")
    p.add_argument("--out", required=True)
    p.add_argument("--n", type=int, default=1500, help="reference successes to perturb")
    p.add_argument("--sigma-mm", type=float, default=5.0)
    p.add_argument("--sigma-deg", type=float, default=5.0)
    p.add_argument("--seed", type=int, default=22)
    a = p.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    panda = builtin_gripper("franka_panda")
    C = camera_to_object()
    np.save(out / "camera_to_object.npy", C)
    rng = np.random.default_rng(a.seed)

    draws = np.load(a.draws)
    (out / "zhou_graspnet.npy").write_bytes(
        write_grasp_set(GraspSet(draws, None, "graspnet", "zhou"), "graspnet", gripper=panda, camera_to_object=C)
    )

    R = load_reference(ResultsStore(a.store).dataset_dir(a.reference))
    pick = rng.choice(len(R), size=min(a.n, len(R)), replace=False)
    T, score = noisy(poses_to_matrices(R.positions[pick], R.quats[pick]), a.sigma_mm / 1000, np.radians(a.sigma_deg), rng)
    gs = GraspSet(T, score, "contact_graspnet", "noisy")
    (out / "noisy_cgn.npz").write_bytes(write_grasp_set(gs, "contact_graspnet", gripper=panda, camera_to_object=C))

    for name, ref in (("zhou_graspnet.npy", draws), ("noisy_cgn.npz", T)):  # both read back to the object-frame poses
        back = read_grasp_set((out / name).read_bytes(), gripper=panda, camera_to_object=C, name=name)
        err = float(np.abs(back.poses - ref).max())
        assert err < 1e-9, (name, err)
        print(
            f"{out / name}: {len(back):,} grasps ({back.format}), scores {'yes' if back.scores is not None else 'no'}, round trip {err:.1e}"
        )
    print(f"reference successes: {len(R):,}; perturbed {len(pick):,} of them (σ {a.sigma_mm} mm, {a.sigma_deg}°)")


if __name__ == "__main__":
    main()
