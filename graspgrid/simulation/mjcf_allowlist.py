"""The allow-list a linkage MJCF must pass before MuJoCo sees it: an MJCF is data, never a path.

Why
---
A linkage gripper's MJCF (``GripperDescription.simulation_mjcf``) comes from whoever wrote the gripper
file, and an uploaded one (``POST /v1/grippers``) is stored and loaded again by every worker that
simulates it. MuJoCo's MJCF can name files on the machine that compiles it: ``<include file=...>``,
the ``file`` attributes of ``<asset>``'s meshes, textures, height fields, skins and models, the
compiler's ``meshdir`` / ``texturedir`` / ``assetdir``, plugins, ``<attach>``. Compiled unchecked,
such an MJCF makes the server and the workers read their own paths, and MuJoCo's error text ("Error
opening file" / "Empty include file" / "no decoder found") tells the uploader whether a path exists.

So :func:`check_linkage_mjcf` runs before any parser that acts on the text (MuJoCo's, or one that
expands entities) and refuses, with one fixed message per element or attribute whatever the value
(it never depends on the file system), everything outside what a linkage MJCF needs. The linkage MJCF
holds no geometry (graspgrid.simulation.linkage: collision geometry comes from the gripper file's
parts, so the filter and the simulation cannot disagree), so the list is short:

* root ``<mujoco>`` with ``<compiler>``, ``<option>`` (``<flag>``), ``<default>``, ``<worldbody>``,
  ``<contact>``, ``<tendon>``, ``<equality>``, ``<actuator>``;
* ``<default>`` classes holding ``default``, ``joint``, ``geom``, ``site``, ``tendon``, ``equality``
  and the actuator shortcuts (a geom *default* is no geometry);
* bodies (``body``, ``inertial``, ``joint``, ``site``), in ``<worldbody>`` (which may hold sites too);
* ``<contact>``: ``exclude``; ``<tendon>``: ``fixed`` (``joint``), ``spatial`` (``site``, ``pulley``);
  ``<equality>``: ``connect``, ``weld``, ``joint``, ``tendon``;
* ``<actuator>``: ``general``, ``motor``, ``position``, ``velocity``, ``intvelocity``, ``damper``,
  ``cylinder``, ``muscle``.

Everything else is refused, among them ``include``, ``asset`` and all in it, ``plugin``,
``extension``, ``instance``, ``model``, ``replicate``, ``attach``, ``frame``, ``composite``,
``flexcomp``, ``deformable``, ``custom``, ``keyframe``, ``visual``, ``statistic``, ``sensor``,
``size`` (its ``memory`` sizes allocations; the linkage's ``<size>`` is not used by the scene
anyway), ``compiler``'s ``lengthrange`` (it simulates at compile time), any ``geom`` outside
``<default>``, ``camera`` and ``light``. Attributes: a name that is not plain lower-case MJCF
(``[a-z][a-z0-9_]*``: no namespaces), or that names a file or directory (contains ``file``, ends
in ``dir``: ``file``, ``fileup``, ``meshdir``, ``texturedir``, ``assetdir``, ...) or refers to an
asset or plugin (``mesh``, ``hfield``, ``material``, ``texture``, ``skin``, ``plugin``,
``instance``, ``content_type``) is refused wherever it is.

The text is parsed with ``xml.etree.ElementTree`` after refusing any document type declaration
(``<!DOCTYPE``, ``<!ENTITY``: no entities to expand) and NUL characters (where MuJoCo's parser
would stop reading); it is bounded in size (1,000,000 bytes), elements (2,000) and depth (64).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

from graspgrid.errors import SpecError

MAX_BYTES = 1_000_000
MAX_ELEMENTS = 2_000
MAX_DEPTH = 64

PREFIX = "gripper file: simulation.mjcf: "
WHY = "(an uploaded MJCF is data: no includes, no files; the gripper's parts carry its geometry)"

# The schema as nested dicts: an element's allowed children, each with its own allowed children.
_Children = dict[str, "_Children"]
_LEAF: _Children = {}
_ACTUATORS: _Children = dict.fromkeys(("general", "motor", "position", "velocity", "intvelocity", "damper", "cylinder", "muscle"), _LEAF)
_DEFAULT: _Children = {}
_DEFAULT.update({"default": _DEFAULT, "joint": _LEAF, "geom": _LEAF, "site": _LEAF, "tendon": _LEAF, "equality": _LEAF, **_ACTUATORS})
_BODY: _Children = {}
_BODY.update({"body": _BODY, "inertial": _LEAF, "joint": _LEAF, "site": _LEAF})
_MUJOCO: _Children = {
    "compiler": _LEAF,
    "option": {"flag": _LEAF},
    "default": _DEFAULT,
    "worldbody": {"body": _BODY, "site": _LEAF},
    "contact": {"exclude": _LEAF},
    "tendon": {"fixed": {"joint": _LEAF}, "spatial": {"site": _LEAF, "pulley": _LEAF}},
    "equality": {"connect": _LEAF, "weld": _LEAF, "joint": _LEAF, "tendon": _LEAF},
    "actuator": _ACTUATORS,
}


def _tags(children: _Children, seen: set[int]) -> set[str]:
    """Every tag the schema allows somewhere below ``children``."""
    if id(children) in seen:
        return set()
    seen.add(id(children))
    return set(children).union(*(_tags(c, seen) for c in children.values()))


_ALLOWED_TAGS = frozenset(_tags({"mujoco": _MUJOCO}, set()))

_ATTR_NAME = re.compile(r"[a-z][a-z0-9_]*\Z")
_REFUSED_ATTRS = frozenset({"mesh", "hfield", "material", "texture", "skin", "plugin", "instance", "content_type"})
_DTD = re.compile(r"<!\s*(doctype|entity|element|attlist|notation)", re.IGNORECASE)


def _show(name: str) -> str:
    """A tag or attribute name fit for a message (the uploader's own text, cut short)."""
    return name if len(name) <= 40 else name[:40] + "..."


def _refuse(what: str) -> SpecError:
    return SpecError(f"{PREFIX}{what} is not allowed {WHY}")


def _attribute_refused(name: str) -> bool:
    low = name.lower()
    return not _ATTR_NAME.match(name) or "file" in low or low.endswith("dir") or low in _REFUSED_ATTRS


def check_linkage_mjcf(text: str) -> None:
    """SpecError naming the element (and attribute) of ``text`` outside the linkage allow-list (module docstring).

    Reads nothing but ``text``: the message is the same whatever a refused path is, and whether or
    not it exists. Passing says only that MuJoCo will read no file for it; whether it loads is MuJoCo's.
    """
    if len(text.encode("utf-8", "surrogatepass")) > MAX_BYTES:
        raise SpecError(f"{PREFIX}larger than {MAX_BYTES} bytes")
    if _DTD.search(text):
        raise _refuse("a document type declaration (<!DOCTYPE>, <!ENTITY>)")
    if "\x00" in text:
        raise SpecError(f"{PREFIX}the linkage MJCF does not load: a NUL character in the text")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise SpecError(f"{PREFIX}the linkage MJCF does not load: not well-formed XML ({e})") from None
    if root.tag != "mujoco":
        raise SpecError(f"{PREFIX}the root element must be <mujoco>, not <{_show(root.tag)}>")
    count = 0
    stack: list[tuple[ET.Element, str, _Children, int]] = [(root, "", {"mujoco": _MUJOCO}, 1)]
    while stack:
        el, parent, allowed, depth = stack.pop()
        count += 1
        if count > MAX_ELEMENTS:
            raise SpecError(f"{PREFIX}more than {MAX_ELEMENTS} elements")
        if depth > MAX_DEPTH:
            raise SpecError(f"{PREFIX}elements nested deeper than {MAX_DEPTH}")
        tag = el.tag
        if tag not in allowed:
            if tag in _ALLOWED_TAGS and parent:
                raise _refuse(f"<{tag}> in <{parent}>")
            raise _refuse(f"<{_show(tag)}>")
        for name in el.attrib:
            if _attribute_refused(name):
                raise _refuse(f"<{tag}> attribute {_show(name)!r}")
        children = allowed[tag]
        stack.extend((c, tag, children, depth + 1) for c in reversed(list(el)))
