"""Import of URDF articulated objects (PartNet-Mobility's ``mobility.urdf`` layout).

Supported: links with ``<collision>`` geometry (``<visual>`` when a link has no collision
element): ``mesh`` (OBJ/STL/PLY/... via trimesh, with ``scale``), ``box``, ``cylinder``,
``sphere``; joints ``revolute``, ``continuous``, ``prismatic`` and ``fixed`` with ``origin``
(xyz, rpy), ``axis``, ``limit`` and ``dynamics`` (damping, friction); ``<inertial><mass>``. A
``floating`` joint from the root link (a free base) is taken as fixed, with a warning and
``obj.meta["fixed_base"]``; one anywhere else is an error.
Links joined by fixed joints are merged into one part, placed in the frame of the upper link.
Mesh paths are resolved against the URDF's folder (``package://pkg/`` is dropped). Meshes that
are not watertight (common in PartNet-Mobility) are closed by hole filling or replaced by their
convex hulls for the part meshes, masses and signed distances (MuJoCo collides with each mesh's
convex hull anyway). Joint ranges follow :mod:`haoi_envs.objects.import_common`. The object
keeps the file's orientation; with ``recentre`` (default) it is shifted so its closed footprint is
centred on the origin and its bottom is at z = 0.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from typing import Any

import numpy as np

from haoi_envs.errors import InvalidArgumentError
from haoi_envs.objects.articulated_object import ArticulatedObject
from haoi_envs.objects.import_common import (
    DEFAULT_DENSITY,
    ImportedPart,
    assemble,
    note_fixed_base,
    primitive_from_pose,
    read_xml,
    region_labels,
)
from haoi_envs.objects.transforms import rpy_to_matrix

MOVABLE = {"revolute": "revolute", "continuous": "revolute", "prismatic": "prismatic"}
SUPPORTED_JOINTS = ("revolute", "continuous", "prismatic", "fixed")


def _floats(text: str | None, default) -> np.ndarray:
    return np.asarray(default if text is None else [float(v) for v in text.split()], float)


def _attr(el: ET.Element, name: str) -> str:
    """The attribute ``name`` of ``el``, which the URDF format requires."""
    value = el.get(name)
    if value is None:
        raise InvalidArgumentError(f"URDF <{el.tag}> without its {name!r} attribute")
    return value


def _child(el: ET.Element, tag: str) -> ET.Element:
    """The child ``<tag>`` of ``el``, which the URDF format requires."""
    child = el.find(tag)
    if child is None:
        raise InvalidArgumentError(f"URDF <{el.tag} name={el.get('name')!r}> without <{tag}>")
    return child


def _origin(el: ET.Element | None) -> np.ndarray:
    t = np.eye(4)
    if el is None:
        return t
    t[:3, :3] = rpy_to_matrix(_floats(el.get("rpy"), (0, 0, 0)))
    t[:3, 3] = _floats(el.get("xyz"), (0, 0, 0))
    return t


def _optional_float(el: ET.Element | None, name: str) -> float | None:
    """The attribute ``name`` of ``el`` as a float; ``None`` without the element or attribute."""
    value = None if el is None else el.get(name)
    return None if value is None else float(value)


def _resolve(filename: str, base_dir: str) -> str:
    if filename.startswith("package://"):
        filename = filename[len("package://") :].split("/", 1)[-1]
    if filename.startswith("file://"):
        filename = filename[len("file://") :]
    path = filename if os.path.isabs(filename) else os.path.join(base_dir, filename)
    if not os.path.exists(path):
        raise InvalidArgumentError(f"mesh file not found: {path}")
    return os.path.abspath(path)


def _geometry(el: ET.Element, base_dir: str, cache: dict) -> list:
    import trimesh

    pose = _origin(el.find("origin"))
    geo = el.find("geometry")
    if geo is None or len(geo) == 0:
        return []
    g = geo[0]
    if g.tag == "box":
        return [primitive_from_pose("box", _floats(g.get("size"), None) / 2, pose)]
    if g.tag == "cylinder":
        size = (float(_attr(g, "radius")), float(_attr(g, "length")) / 2)
        return [primitive_from_pose("cylinder", size, pose)]
    if g.tag == "sphere":
        return [primitive_from_pose("sphere", (float(_attr(g, "radius")),), pose)]
    if g.tag == "mesh":
        path = _resolve(_attr(g, "filename"), base_dir)
        scale = _floats(g.get("scale"), (1, 1, 1))
        if scale.size == 1:
            scale = np.repeat(scale, 3)
        key = (path, tuple(scale))
        if key not in cache:
            m = trimesh.load(path, force="mesh")
            m.apply_scale(scale) if np.allclose(scale, scale[0]) else m.apply_transform(
                np.diag([*scale, 1.0])
            )
            cache[key] = m
        return [primitive_from_pose("mesh", scale, pose, mesh_file=path, mesh=cache[key])]
    raise InvalidArgumentError(f"unsupported URDF geometry <{g.tag}>")


def load_urdf(
    path: str | os.PathLike,
    graspable_links: list[str] | Mapping[str, str] | None = None,
    category: str = "custom",
    joint_range_override: Mapping[str, tuple[float, float]] | None = None,
    *,
    density: float = DEFAULT_DENSITY,
    recentre: bool = True,
    name: str | None = None,
) -> ArticulatedObject:
    """Loads a URDF articulated object.

    Args:
        path: the ``.urdf`` file.
        graspable_links: link names whose oriented bounding boxes become grasp regions (label
            ``"handle"``), or a mapping ``{link: label}``; ``None``: one region per moving part
            (see :mod:`haoi_envs.objects.import_common`).
        category: the object's category.
        joint_range_override: ``{joint: (closed, open)}`` in the file's joint values (rad or m),
            replacing the limits (see :mod:`haoi_envs.objects.import_common`).
        density: kg/m^3 for links without ``<inertial><mass>``.
        recentre: shift so the closed footprint is centred and the bottom is at z = 0.
        name: object name (default: the robot name).

    Raises:
        InvalidChoiceError: an unknown graspable link (lists the links) or override joint.
        InvalidArgumentError: unsupported joint types or geometry, missing files, no joints, a
            file that is not XML or not a URDF.

    Warns:
        UserWarning: a floating root joint was taken as fixed (``obj.meta["fixed_base"]``).
    """
    path = os.path.abspath(os.fspath(path))
    root = read_xml(path, "URDF")
    if root.tag != "robot":
        raise InvalidArgumentError(
            f"{path}: a URDF's root element is <robot>, found <{root.tag}>"
            + (" (an MJCF file: use load_mjcf)" if root.tag == "mujoco" else "")
        )
    base_dir = os.path.dirname(path)
    cache: dict = {}
    links: dict[str, dict] = {}
    for ln in root.findall("link"):
        els = ln.findall("collision") or ln.findall("visual")
        prims = [p for el in els for p in _geometry(el, base_dir, cache)]
        m = ln.find("inertial/mass")
        links[_attr(ln, "name")] = {
            "prims": prims,
            "mass": None if m is None else float(_attr(m, "value")),
        }
    link_names = list(links)
    labels = region_labels(graspable_links, "graspable link", link_names)
    joints: list[dict[str, Any]] = []
    for jel in root.findall("joint"):
        jt = jel.get("type")
        if jt not in (*SUPPORTED_JOINTS, "floating"):
            raise InvalidArgumentError(
                f"joint {jel.get('name')!r}: unsupported type {jt!r} "
                f"(supported: {SUPPORTED_JOINTS})"
            )
        lim, dyn, axis = jel.find("limit"), jel.find("dynamics"), jel.find("axis")
        low = _optional_float(lim, "lower")
        up = _optional_float(lim, "upper")
        if jt == "continuous":
            low = up = None
        if jt == "revolute" and low is not None and up is not None and low == up == 0:
            low = up = None  # no limits given
        joints.append(
            {
                "name": jel.get("name"),
                "utype": jt,
                "parent": _attr(_child(jel, "parent"), "link"),
                "child": _attr(_child(jel, "child"), "link"),
                "origin": _origin(jel.find("origin")),
                "axis": _floats(None if axis is None else axis.get("xyz"), (1, 0, 0)),
                "lower": low,
                "upper": up,
                "damping": _optional_float(dyn, "damping"),
                "frictionloss": _optional_float(dyn, "friction"),
            }
        )
    children = {j["child"] for j in joints}
    roots = [n for n in link_names if n not in children]
    if len(roots) != 1:
        raise InvalidArgumentError(f"URDF must have exactly one root link, found {roots}")
    freed = []
    for j in joints:
        if j["utype"] == "floating":
            if j["parent"] != roots[0]:
                raise InvalidArgumentError(
                    f"joint {j['name']!r}: unsupported type 'floating' below the root link "
                    f"(supported: {SUPPORTED_JOINTS}; a floating root joint is fixed)"
                )
            j["utype"] = "fixed"
            freed.append(j["name"])
    meta = {"source": path, "format": "urdf"}
    note_fixed_base(path, freed, meta)
    by_parent: dict[str, list[dict]] = {}
    for j in joints:
        by_parent.setdefault(j["parent"], []).append(j)
    # walk the tree: parts are groups of links joined by fixed joints
    items: list[ImportedPart] = []
    group_of: dict[str, tuple[str, np.ndarray]] = {}  # link -> (part name, link pose in part)

    def add_part(link: str, parent: str | None, rest: np.ndarray, joint: dict | None) -> None:
        item = ImportedPart(link, parent, rest, [], {}, joint=joint)
        items.append(item)
        masses: list[float | None] = []
        stack = [(link, np.eye(4))]
        pending = []
        while stack:
            ln, t = stack.pop(0)
            group_of[ln] = (link, t)
            item.links[ln] = [
                primitive_from_pose(p.kind, p.size, t @ p.pose, mesh_file=p.mesh_file, mesh=p.mesh)
                for p in links[ln]["prims"]
            ]
            item.primitives += item.links[ln]
            masses.append(links[ln]["mass"])
            for j in by_parent.get(ln, []):
                if j["utype"] == "fixed":
                    stack.append((j["child"], t @ j["origin"]))
                else:
                    pending.append((j, t))
        known = [m for m in masses if m is not None]
        if masses and len(known) == len(masses) and all(m > 0 for m in known):
            item.mass = float(sum(known))
        for j, t in pending:
            spec = {
                "name": j["name"],
                "type": MOVABLE[j["utype"]],
                "axis": j["axis"],
                "pos": np.zeros(3),
                "lower": j["lower"],
                "upper": j["upper"],
                "damping": j["damping"],
                "frictionloss": j["frictionloss"],
            }
            add_part(j["child"], link, t @ j["origin"], spec)

    add_part(roots[0], None, np.eye(4), None)
    return assemble(
        items,
        category=category,
        name=name or root.get("name") or "urdf_object",
        labels=labels,
        overrides=joint_range_override,
        density=density,
        recentre=recentre,
        meta=meta,
    )
