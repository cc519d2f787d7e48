"""Grasp sets in the results store: content-addressed, idempotent, checked on read, listed newest first."""

from __future__ import annotations

import numpy as np
import pytest

from graspgrid.errors import ChunkFileError
from graspgrid.grippers.builtins import builtin_gripper
from graspgrid.io.grasp_formats import GraspSet
from graspgrid.io.grasp_set_store import grasp_set_meta, list_grasp_sets, load_grasp_set, put_grasp_set
from graspgrid.io.results_store import ResultsStore


def _set(n: int, seed: int, scores: bool = True) -> GraspSet:
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, 3] = rng.uniform(-0.1, 0.1, (n, 3))
    return GraspSet(T, rng.uniform(size=n) if scores else None, "npz", f"set{seed}")


def test_put_is_content_addressed_idempotent_and_per_gripper(tmp_path):
    store = ResultsStore(tmp_path)
    panda, robotiq = builtin_gripper("franka_panda").content_hash(), builtin_gripper("robotiq_2f85").content_hash()
    gs = _set(7, 1)
    meta, created = put_grasp_set(store, gs, gripper="franka_panda", gripper_hash=panda)
    assert created and meta["grasps"] == 7 and meta["has_scores"] and meta["content_hash"] == gs.content_hash()
    again, created2 = put_grasp_set(store, _set(7, 1), gripper="franka_panda", gripper_hash=panda)
    assert not created2 and again == meta
    other, _ = put_grasp_set(store, gs, gripper="robotiq_2f85", gripper_hash=robotiq)
    assert other["id"] != meta["id"]  # the same poses converted for another gripper are another set
    got, poses, scores = load_grasp_set(store, meta["id"])
    assert got == meta and np.array_equal(poses, gs.poses) and np.array_equal(scores, gs.scores)
    assert not any(p.name.startswith(".") for p in (tmp_path / "grasp_sets").iterdir())  # no temporaries left


def test_a_damaged_copy_or_a_bad_id_is_refused(tmp_path):
    store = ResultsStore(tmp_path)
    meta, _ = put_grasp_set(store, _set(5, 2, scores=False), gripper="franka_panda", gripper_hash="0" * 16)
    assert load_grasp_set(store, meta["id"])[2] is None
    path = tmp_path / "grasp_sets" / f"{meta['id']}.npz"
    other = tmp_path / "other.npz"
    np.savez(other, poses=np.tile(np.eye(4), (5, 1, 1)))
    path.write_bytes(other.read_bytes())
    with pytest.raises(ChunkFileError, match="damaged"):
        load_grasp_set(store, meta["id"])
    path.write_bytes(b"garbage")
    with pytest.raises(ChunkFileError, match="unreadable"):
        load_grasp_set(store, meta["id"])
    with pytest.raises(ChunkFileError, match="16 hex digits"):
        grasp_set_meta(store, "../../etc/passwd")
    assert grasp_set_meta(store, "f" * 16) is None


def test_list_pages_newest_first(tmp_path):
    store = ResultsStore(tmp_path)
    ids = [put_grasp_set(store, _set(3, s), gripper="franka_panda", gripper_hash="0" * 16)[0]["id"] for s in range(4)]
    page, total = list_grasp_sets(store, limit=2, offset=1)
    assert total == 4 and [m["id"] for m in page] == ids[::-1][1:3]
    assert list_grasp_sets(ResultsStore(tmp_path / "empty"))[1] == 0
