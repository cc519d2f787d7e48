"""The gripper picture (graspgrid/grippers/figure.py): every built-in renders, every part and marker is drawn where it is."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from graspgrid.grippers import builtin_names
from graspgrid.grippers.builtins import builtin_gripper
from graspgrid.grippers.figure import gripper_figure, write_gripper_figure
from graspgrid.grippers.summary import gripper_summary, parts_by_body

BUILTINS = builtin_names()


def _gids(ax) -> list[str]:
    return [a.get_gid() for a in ax.get_children() if a.get_gid()]


def _by_label(fig):
    return {ax.get_label(): ax for ax in fig.axes}


@pytest.fixture(scope="module", params=BUILTINS)
def drawn(request):
    desc = builtin_gripper(request.param)
    return desc, gripper_figure(desc)


def test_three_views_in_metres(drawn):
    desc, fig = drawn
    axes = _by_label(fig)
    assert set(axes) == {"front", "side", "isometric"}
    assert (axes["front"].get_xlabel(), axes["front"].get_ylabel()) == ("x [m]", "z [m]")
    assert (axes["side"].get_xlabel(), axes["side"].get_ylabel()) == ("y [m]", "z [m]")
    assert axes["isometric"].name == "3d"
    assert desc.name in fig.get_suptitle()


def test_every_part_pad_and_marker_is_drawn_in_every_view(drawn):
    desc, fig = drawn
    expected = {f"part:{p.name}" for p in desc.collision_parts} | {"pad:left", "pad:right", "closing_region", "tcp"}
    frame_axes = {"front": "xz", "side": "yz", "isometric": "xyz"}
    for label, ax in _by_label(fig).items():
        gids = _gids(ax)
        assert expected <= set(gids), f"{label}: missing {expected - set(gids)}"
        assert {f"axis:{a}" for a in frame_axes[label]} <= set(gids)
        # each part once per view (no part drawn twice, none lost to a name clash)
        assert sum(g.startswith("part:") for g in gids) == len(desc.collision_parts)


def test_projected_parts_and_closing_region_sit_where_the_description_puts_them(drawn):
    desc, fig = drawn
    front = _by_label(fig)["front"]
    artists = {a.get_gid(): a for a in front.get_children() if a.get_gid()}
    for part in desc.collision_parts:
        xy = artists[f"part:{part.name}"].get_xy()
        np.testing.assert_allclose(xy.min(0), part.lo[[0, 2]], atol=1e-9)
        np.testing.assert_allclose(xy.max(0), part.hi[[0, 2]], atol=1e-9)
    region = artists["closing_region"]
    cr = desc.closing_region
    np.testing.assert_allclose(region.get_xy(), cr.lo[[0, 2]], atol=1e-12)
    np.testing.assert_allclose((region.get_width(), region.get_height()), (cr.hi - cr.lo)[[0, 2]], atol=1e-12)
    tcp_line = artists["tcp"]
    np.testing.assert_allclose((tcp_line.get_xdata()[0], tcp_line.get_ydata()[0]), (0.0, desc.tcp_z))


def test_linkage_pads_are_drawn_along_their_path():
    desc = builtin_gripper("robotiq_2f85")
    assert desc.pad_path, "the 2F-85 records its pad path"
    gids = _gids(_by_label(gripper_figure(desc))["front"])
    for side in ("left", "right"):
        assert sum(g.startswith(f"swept_pad:{side}:") for g in gids) == len(desc.pad_path) - 1
        assert f"pad_path:{side}" in gids


def test_the_legend_names_every_part_by_body(drawn):
    desc, fig = drawn
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    for body, parts in parts_by_body(desc).items():
        line = next(t for t in texts if t.startswith(f"{body}:"))
        assert all(p.name in line for p in parts)


@pytest.mark.parametrize("name", BUILTINS)
def test_write_gives_a_png_of_sensible_size(tmp_path, name):
    out = write_gripper_figure(builtin_gripper(name), tmp_path / "sub" / f"{name}.png", dpi=80)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size == (16 * 80, round(7.2 * 80))
        # a drawn figure, not a blank canvas: many distinct colours
        assert len(im.convert("RGB").getcolors(maxcolors=1 << 20)) > 50
    assert 20_000 < out.stat().st_size < 2_000_000


def test_summary_lists_every_part_with_its_body():
    desc = builtin_gripper("umi_gripper")
    s = gripper_summary(desc)
    assert s["name"] == "umi_gripper" and s["hash"] == desc.content_hash() and s["kinematics"] == "prismatic"
    assert {(p["name"], p["body"]) for p in s["parts"]} == {(p.name, b) for b, ps in parts_by_body(desc).items() for p in ps}
    assert s["max_opening"] == pytest.approx(desc.max_opening, abs=1e-6)
    assert s["pads"]["left"]["lo"][0] == pytest.approx(float(desc.left_finger.lo[0]), abs=1e-6)
