"""An uploaded linkage MJCF is data, never a path (graspgrid/simulation/mjcf_allowlist.py).

Finding: a linkage gripper uploaded with ``<include file="/abs/secret.xml"/>`` or ``<asset><mesh
file=...>`` in its MJCF was accepted and stored, so every worker compiled it and read that server path
again, and MuJoCo's error text ("Error opening file" / "Empty include file") told the uploader whether
a path exists. Now the MJCF passes an allow-list before MuJoCo sees it: an include, an asset, a plugin,
a file or directory attribute, a document type declaration or a geom on a body is refused (SpecError,
HTTP 422) naming the element, with the same message whether the path exists or not. The base upload
(the built-in Robotiq 2F-85's file and its linkage MJCF) still loads.
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import pytest

from graspgrid import grippers
from graspgrid.errors import SpecError
from graspgrid.grippers.builtins import builtin_gripper
from graspgrid.grippers.stored import description_from_stored, description_to_stored
from graspgrid.simulation import linkage
from graspgrid.simulation.linkage import load_uploaded_gripper
from graspgrid.simulation.mjcf_allowlist import check_linkage_mjcf
from graspgrid.simulation.spec import SimulationSpec

MJCF_NAME = "robotiq_2f85_linkage.xml"
YAML = (grippers.DATA_DIR / "robotiq_2f85.yaml").read_bytes()
BASE = (grippers.DATA_DIR / MJCF_NAME).read_text()
TOP = '<mujoco model="robotiq_2f85">'
COMPILER = '<compiler angle="radian" autolimits="true" />'
PAD_BODY = '<body name="left_pad" pos="0 -0.0189 0.01352">'
SECRET = "TOPSECRET-5f0c2a"
LEAKS = ("Error opening file", "Empty include", "XML parse error", "Empty file", "no decoder", "No such file")


def _edit(old: str, new: str) -> str:
    assert BASE.count(old) == 1, old
    return BASE.replace(old, new)


def _include(path) -> str:
    return _edit(TOP, f'{TOP}<include file="{path}"/>')


@pytest.fixture
def secret(tmp_path):
    """A real file on this (the server's) machine, a valid MJCF fragment that MuJoCo would include."""
    p = tmp_path / "secret.xml"
    p.write_text(f'<mujoco><custom><text name="{SECRET}" data="{SECRET}"/></custom></mujoco>')
    return p


def _upload_error(mjcf: str) -> str:
    with pytest.raises(SpecError) as e:
        load_uploaded_gripper(YAML, {MJCF_NAME: mjcf.encode()})
    return str(e.value)


@pytest.fixture
def no_mujoco(monkeypatch):
    """MuJoCo unusable by the linkage hand: a refused MJCF must be refused before MuJoCo sees it."""

    class NoMujoco:
        def __getattr__(self, name):
            raise AssertionError(f"MuJoCo used (mujoco.{name}) on an MJCF the allow-list should refuse")

    monkeypatch.setattr(linkage, "mujoco", NoMujoco())


def test_the_base_upload_still_loads():
    desc = load_uploaded_gripper(YAML, {MJCF_NAME: BASE.encode()})
    assert desc.simulation_mjcf == builtin_gripper("robotiq_2f85").simulation_mjcf == BASE
    check_linkage_mjcf(BASE)


def test_an_include_is_refused_with_one_message_whether_the_path_exists_or_not(secret, tmp_path):
    missing = tmp_path / "no_such_dir" / "secret.xml"
    # what this closes: MuJoCo itself reads the server's file into the model, and tells a missing one apart
    m = mujoco.MjModel.from_xml_string(_include(secret))
    assert m.ntext == 1 and mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_TEXT, 0) == SECRET
    with pytest.raises(ValueError, match="Error opening file"):
        mujoco.MjModel.from_xml_string(_include(missing))
    existing, absent = _upload_error(_include(secret)), _upload_error(_include(missing))
    assert existing == absent
    assert "<include> is not allowed" in existing and "no includes, no files" in existing
    assert str(tmp_path) not in existing and SECRET not in existing
    assert not any(w in existing for w in LEAKS)


@pytest.mark.parametrize(
    "mjcf,needle",
    [
        (_edit(TOP, TOP + '<asset><mesh name="m" file="{secret}"/></asset>'), "<asset> is not allowed"),
        (_edit(TOP, TOP + '<asset><texture name="t" type="2d" file="{secret}"/></asset>'), "<asset> is not allowed"),
        (_edit(COMPILER, '<compiler angle="radian" autolimits="true" meshdir="{dir}"/>'), "<compiler> attribute 'meshdir'"),
        (_edit(COMPILER, '<compiler angle="radian" autolimits="true" assetdir="{dir}"/>'), "<compiler> attribute 'assetdir'"),
        (_edit(TOP, TOP + '<extension><plugin plugin="mujoco.sdf.torus"/></extension>'), "<extension> is not allowed"),
        (_edit(PAD_BODY, PAD_BODY + '<plugin instance="sdf"/>'), "<plugin> is not allowed"),
        (
            '<?xml version="1.0"?>\n<!DOCTYPE mujoco [<!ENTITY s SYSTEM "file://{secret}">]>\n' + _edit(TOP, '<mujoco model="&s;">'),
            "document type declaration (<!DOCTYPE>, <!ENTITY>) is not allowed",
        ),
        (_edit(PAD_BODY, PAD_BODY + '<geom type="sphere" size="0.01"/>'), "<geom> in <body> is not allowed"),
        (_edit(PAD_BODY, PAD_BODY + '<site name="s" material="m"/>'), "<site> attribute 'material' is not allowed"),
        (_edit(TOP, TOP + '<include file="{secret}"/>').replace("include", "Include"), "<Include> is not allowed"),
        (_edit(TOP, TOP + '<model name="m" file="{secret}"/>'), "<model> is not allowed"),
        (_edit(PAD_BODY, PAD_BODY + '<attach model="m" prefix="x"/>'), "<attach> is not allowed"),
        (_edit(TOP, TOP + '<size memory="64G"/>'), "<size> is not allowed"),
    ],
    ids=[
        "asset_mesh_file",
        "asset_texture_file",
        "compiler_meshdir",
        "compiler_assetdir",
        "extension_plugin",
        "body_plugin",
        "doctype_entity",
        "geom_in_body",
        "material_attribute",
        "include_other_case",
        "model_asset",
        "attach",
        "size_memory",
    ],
)
def test_refused_mjcf_names_the_element_and_never_reaches_mujoco(mjcf, needle, secret, no_mujoco):
    msg = _upload_error(mjcf.format(secret=secret, dir=secret.parent))
    assert needle in msg and msg.startswith("gripper file: simulation.mjcf: "), msg
    assert str(secret.parent) not in msg and SECRET not in msg


def test_a_geom_default_is_no_geometry_and_passes():
    check_linkage_mjcf(_edit('<joint axis="1 0 0" />', '<joint axis="1 0 0" /><geom contype="0"/>'))


@pytest.mark.parametrize(
    "mjcf,needle",
    [
        ("<mujoco>" + "<default>" * 70 + "</default>" * 70 + "</mujoco>", "nested deeper than 64"),
        ("<mujoco><worldbody>" + "<site/>" * 2_100 + "</worldbody></mujoco>", "more than 2000 elements"),
        ("<mujoco/>" + " " * 1_000_001, "larger than 1000000 bytes"),
        ("<mujoco/>\x00<include/>", "NUL character"),
        ("<robot/>", "the root element must be <mujoco>"),
    ],
    ids=["depth", "elements", "bytes", "nul", "root"],
)
def test_bounds(mjcf, needle):
    with pytest.raises(SpecError, match=needle):
        check_linkage_mjcf(mjcf)


def test_a_stored_malicious_gripper_is_refused_when_a_worker_loads_it(secret, no_mujoco):
    """One stored before the allow-list: the worker's linkage hand refuses it without reading the path."""
    evil = replace(builtin_gripper("robotiq_2f85"), name="stored_evil", simulation_mjcf=_include(secret))
    back = description_from_stored(description_to_stored(evil), evil.content_hash())
    with pytest.raises(SpecError, match="<include> is not allowed"):
        linkage.linkage_hand(back, SimulationSpec())


def _post(api, mjcf: str, yaml: bytes = YAML):
    files = [("file", ("hand.yaml", yaml)), ("meshes", (MJCF_NAME, mjcf.encode()))]
    return api.post("/v1/grippers", files=files)


@pytest.mark.cluster
def test_over_http_a_malicious_mjcf_is_422_and_reveals_nothing(api, controller, secret, tmp_path):
    store = controller.tmp / "store" / "grippers"
    before = sorted(store.iterdir()) if store.is_dir() else []
    missing = tmp_path / "no_such_dir" / "secret.xml"
    details = []
    for mjcf in (_include(secret), _include(missing), _edit(TOP, f'{TOP}<asset><mesh name="m" file="{secret}"/></asset>')):
        r = _post(api, mjcf)
        assert r.status_code == 422, r.text
        details.append(r.json()["detail"])
    assert details[0] == details[1]  # the same whether the server path exists or not
    assert "<include> is not allowed" in details[0] and "<asset> is not allowed" in details[2]
    for d in details:
        assert str(tmp_path) not in d and SECRET not in d and not any(w in d for w in LEAKS), d
    assert (sorted(store.iterdir()) if store.is_dir() else []) == before  # nothing stored


@pytest.mark.cluster
def test_over_http_the_base_upload_is_accepted(api):
    renamed = YAML.replace(b'name: "robotiq_2f85"', b'name: "uploaded_safe_2f85"', 1)
    r = _post(api, BASE, renamed)
    assert r.status_code in (200, 201), r.text
    assert r.json()["kinematics"] == "linkage"
