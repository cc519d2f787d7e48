"""``graspgrid gripper list|show|check``, run as a real subprocess."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from PIL import Image

from graspgrid.grippers import BUILTIN_FILES, DATA_DIR

GRASPGRID = [sys.executable, "-m", "cli.main"]
DOCS = Path(__file__).resolve().parents[2] / "docs" / "grippers.md"


def _run(*args):
    return subprocess.run([*GRASPGRID, "gripper", *args], capture_output=True, text=True)


def _doc_example() -> str:
    """The annotated minimal gripper file of docs/grippers.md (its first yaml block)."""
    m = re.search(r"```yaml\n(.*?)```", DOCS.read_text(), re.S)
    assert m, "docs/grippers.md has a yaml example"
    return m.group(1)


def test_list_names_every_builtin_once_with_the_default():
    r = _run("list")
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout.strip().splitlines()[-1])["grippers"]
    names = [g["name"] for g in rows]
    assert sorted(names) == sorted({*BUILTIN_FILES, "franka_panda_boxes"})
    assert [g["name"] for g in rows if g["default"]] == ["franka_panda"]
    assert {g["name"]: g["kinematics"] for g in rows}["robotiq_2f85"] == "linkage"


def test_show_writes_a_png_for_a_builtin_and_for_a_file(tmp_path):
    r = _run("show", "umi_gripper", "--out", str(tmp_path / "umi.png"), "--dpi", "60")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout.strip().splitlines()[-1])
    assert info["gripper"] == "umi_gripper" and Path(info["out"]).is_file()
    with Image.open(info["out"]) as im:
        assert im.format == "PNG" and im.size == (16 * 60, round(7.2 * 60))
    f = tmp_path / "jaw.yaml"
    f.write_text(_doc_example())
    r = _run("show", str(f), "--out", str(tmp_path / "jaw.png"), "--dpi", "40")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1])["gripper"] == "two_box_jaw"
    assert (tmp_path / "jaw.png").read_bytes()[:4] == b"\x89PNG"


def test_show_refuses_an_unknown_gripper(tmp_path):
    r = _run("show", "no_such_hand", "--out", str(tmp_path / "x.png"))
    assert r.returncode == 2
    assert "unknown gripper 'no_such_hand'" in r.stderr and not (tmp_path / "x.png").exists()


def test_check_the_documented_example_prints_its_summary(tmp_path):
    f = tmp_path / "jaw.yaml"
    f.write_text(_doc_example())
    r = _run("check", str(f))
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["valid"] is True and s["name"] == "two_box_jaw" and s["kinematics"] == "prismatic"
    assert s["max_opening"] == pytest.approx(0.08)  # 80 mm at scale 0.001
    assert s["tcp"] == pytest.approx([0.0, 0.0, 0.1])
    assert {(p["name"], p["body"], p["kind"]) for p in s["parts"]} == {
        ("palm", "palm", "box"),
        ("left_finger", "left_finger", "box"),
        ("right_finger", "right_finger", "box"),
    }
    assert set(s["pads"]) == {"left", "right"} and len(s["hash"]) == 16
    assert s["simulation_model"] == "generated"


def test_check_a_builtin_file_reports_its_convex_parts():
    r = _run("check", str(DATA_DIR / BUILTIN_FILES["robotiq_2f85"]))
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["name"] == "robotiq_2f85" and s["kinematics"] == "linkage" and len(s["pad_path"]) >= 2
    assert s["simulation_model"] == "mjcf"  # its linkage MJCF, named by the file
    assert all(p["kind"] == "convex" and p["vertices"] >= 4 for p in s["parts"])


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda d: d.pop("tcp"), "tcp"),
        (lambda d: d.update(max_opening=60), "max_opening"),
        (lambda d: d["pads"]["left"].update(part="palm"), "pads.left.part"),
        (lambda d: d.update(colour="red"), "colour"),
    ],
    ids=["missing-tcp", "wrong-opening", "pad-on-palm", "unknown-key"],
)
def test_check_a_bad_file_exits_2_naming_the_field(tmp_path, edit, field):
    data = yaml.safe_load(_doc_example())
    edit(data)
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(data))
    r = _run("check", str(f))
    assert r.returncode == 2, r.stdout
    assert f"gripper file: {field}:" in r.stderr, r.stderr
    assert r.stdout == ""


def test_check_a_missing_file_exits_2(tmp_path):
    r = _run("check", str(tmp_path / "absent.yaml"))
    assert r.returncode == 2 and "does not exist" in r.stderr
