"""Steps shared by the URDF and MJCF importers.

Joint-range mapping to the q = 0-closed convention: a file joint value ``theta`` becomes
``q = sign (theta - closed)`` with range ``(0, q_max)``. The closed value is the joint limit
nearest to the file's zero (ties: the lower limit); when it is the upper limit the axis is flipped
(``sign = -1``) so increasing q still moves away from closed. Joints without limits (URDF
``continuous``, unlimited MJCF hinges) are closed at 0 with ``q_max = 2 pi`` (revolute; an
unlimited slide is an error). An override ``(closed, open)`` in file values replaces all this
(``open < closed`` flips the axis). The part's rest pose is the file pose at ``theta = closed``, so
the part frame at q = 0 is the file's link frame moved to the closed state. The mapping of each
joint is kept in ``obj.meta["joint_map"]`` as ``{name: (closed, sign)}``.

Grasp regions are the oriented bounding boxes of named links or bodies; without names
(``None``) each moving part gets one, the box of the whole part, named after the part, labelled
:data:`DEFAULT_REGION_LABEL` and approached from the face that leads as the part opens (a drawer's
front, a door's or lid's outer face).
"""

from __future__ import annotations

import os
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping

import numpy as np

from haoi_envs.errors import InvalidArgumentError, InvalidChoiceError
from haoi_envs.objects.grasp_region import GraspRegion
from haoi_envs.objects.joint_physics import (
    GRAVITY,
    HOLD_FACTOR,
    hinge_armature,
    slide_armature,
    slide_friction,
)
from haoi_envs.objects.primitive import Primitive
from haoi_envs.objects.primitive_mesh import primitive_mesh
from haoi_envs.objects.transforms import axis_angle_matrix, matrix_to_quat

UNLIMITED_RANGE = 2 * np.pi
"""Range of a joint without limits (continuous), radians."""

PLACEHOLDER_RADIUS = 0.002
"""A part with no geometry (an empty link) gets a sphere of this radius at its origin, metres."""

DEFAULT_DENSITY = 300.0
"""Default density of imported parts without a mass, kg/m^3 (hollow furniture-like objects)."""

DEFAULT_REGION_LABEL = "outer face"
"""Label of the grasp region a moving part gets when no graspable links or bodies are named."""


def read_xml(path: str, what: str) -> ET.Element:
    """The root element of an XML file, with one-line errors for a missing or non-XML file.

    Args:
        path: the file.
        what: the format named in errors, e.g. ``"URDF"``.

    Raises:
        InvalidArgumentError: the file does not exist, or is not XML (the parser's reason, e.g.
            ``syntax error: line 1, column 0``).
    """
    if not os.path.exists(path):
        raise InvalidArgumentError(f"{what} file not found: {path}")
    if os.path.isdir(path):
        raise InvalidArgumentError(f"{what} path is a folder, not a file: {path}")
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as e:
        raise InvalidArgumentError(f"{path} is not an XML {what} file ({e})") from None
    except UnicodeDecodeError:
        raise InvalidArgumentError(f"{path} is not an XML {what} file (binary content)") from None


def closed_mapping(
    name: str,
    jtype: str,
    lower: float | None,
    upper: float | None,
    override: tuple[float, float] | None,
) -> tuple[float, float, float]:
    """``(closed, sign, q_max)`` of one joint (see the module docstring).

    Raises:
        InvalidArgumentError: an empty range, or an unlimited prismatic joint.
    """
    if override is not None:
        closed, opened = (float(v) for v in override)
        sign = 1.0 if opened >= closed else -1.0
        q_max = abs(opened - closed)
    elif lower is None or upper is None:
        if jtype == "prismatic":
            raise InvalidArgumentError(
                f"joint {name!r}: prismatic joint without limits; pass joint_range_override"
            )
        closed, sign, q_max = 0.0, 1.0, UNLIMITED_RANGE
    elif upper < lower:
        raise InvalidArgumentError(f"joint {name!r}: lower limit {lower} > upper limit {upper}")
    elif abs(lower) <= abs(upper):
        closed, sign, q_max = float(lower), 1.0, float(upper - lower)
    else:
        closed, sign, q_max = float(upper), -1.0, float(upper - lower)
    if not q_max > 0:
        raise InvalidArgumentError(f"joint {name!r}: empty range (closed = open = {closed})")
    return closed, sign, q_max


def joint_motion(jtype: str, axis: np.ndarray, pos: np.ndarray, value: float) -> np.ndarray:
    """``(4, 4)`` transform of a joint at ``value`` in its child frame (hinge about ``pos``)."""
    t = np.eye(4)
    if jtype == "revolute":
        r = axis_angle_matrix(axis, value)
        t[:3, :3] = r
        t[:3, 3] = pos - r @ pos
    else:
        t[:3, 3] = value * np.asarray(axis)
    return t


def primitive_from_pose(kind: str, size, pose: np.ndarray, **kw) -> Primitive:
    """A primitive placed by a ``(4, 4)`` pose in its part frame."""
    return Primitive(kind, np.asarray(size, float), pose[:3, 3], matrix_to_quat(pose[:3, :3]), **kw)


def placeholder() -> Primitive:
    """The tiny sphere that stands in for the geometry of an empty part."""
    return Primitive("sphere", np.array([PLACEHOLDER_RADIUS]))


def note_fixed_base(path: str, joints: list[str], meta: dict) -> None:
    """Records (``meta["fixed_base"]``) and warns that free-floating roots were fixed in place.

    Args:
        path: the imported file (named in the warning).
        joints: the free (MJCF) or floating (URDF) root joints that were dropped.
        meta: the object's provenance, updated in place.
    """
    if not joints:
        return
    meta["fixed_base"] = list(joints)
    warnings.warn(
        f"{os.path.basename(path)}: dropped the root's free joint(s) {joints}; the base is fixed "
        "where the file places it (recorded in obj.meta['fixed_base'])",
        stacklevel=3,
    )


def default_joint_physics(
    jtype: str, mass: float, com_world: np.ndarray, axis_world: np.ndarray, origin_world: np.ndarray
) -> dict[str, float]:
    """Damping, frictionloss and armature for an imported joint from its part's mass and CoM
    (the rules of :mod:`haoi_envs.objects.joint_physics`)."""
    if jtype == "prismatic":
        return {
            "damping": max(1.0, 2.0 * mass),
            "frictionloss": slide_friction(mass),
            "armature": slide_armature(mass),
        }
    rel = com_world - origin_world
    lever = float(np.linalg.norm(rel - np.dot(rel, axis_world) * axis_world))
    horizontal = float(np.sqrt(max(0.0, 1.0 - axis_world[2] ** 2)))
    return {
        "damping": max(0.01, 2.0 * mass * lever * lever),
        "frictionloss": max(0.05, HOLD_FACTOR * mass * GRAVITY * lever * horizontal),
        "armature": hinge_armature(mass, max(lever, 0.01)),
    }


def obb_region(
    name: str,
    part: str,
    label: str,
    prims: list[Primitive],
    part_pose: np.ndarray,
    centre_world: np.ndarray,
    toward: np.ndarray | None = None,
) -> GraspRegion:
    """The oriented bounding box of some primitives as a grasp region.

    Args:
        name, part, label: region identity.
        prims: the primitives (part frame) of the named link or body.
        part_pose: ``(4, 4)`` pose of the part at q = 0.
        centre_world: ``(3,)`` centre of the object's bounds at q = 0.
        toward: ``(3,)`` object-frame direction the approach should face; ``None``: away from
            ``centre_world``.

    Returns:
        A region whose approach is the box face normal pointing most along ``toward`` (by
        default, most away from the object's centre).
    """
    import trimesh

    pts = np.concatenate([np.asarray(primitive_mesh(p).vertices) for p in prims])
    to_origin, extents = trimesh.bounds.oriented_bounds(pts)
    box_pose = np.linalg.inv(to_origin)  # OBB frame in the part frame
    rot, centre = box_pose[:3, :3], box_pose[:3, 3]
    c_world = part_pose[:3, :3] @ centre + part_pose[:3, 3]
    away = c_world - centre_world if toward is None else np.asarray(toward, float)
    if np.linalg.norm(away) < 1e-9:
        away = np.array([1.0, 0.0, 0.0])
    best, best_dot = 0, -np.inf
    for k in range(3):
        for s in (1.0, -1.0):
            dot = float(np.dot(part_pose[:3, :3] @ (s * rot[:, k]), away))
            if dot > best_dot:
                best, best_dot, sign = k, dot, s
    z = sign * rot[:, best]
    others = [k for k in range(3) if k != best]
    x = rot[:, others[0]]
    half = 0.5 * np.asarray(extents)
    half_ext = np.array([half[others[0]], half[others[1]], half[best]])
    return GraspRegion.from_approach(
        name, part, label, centre, z, np.maximum(half_ext, 1e-4), x_hint=x
    )


def region_labels(names, what: str, valid: list[str]) -> dict[str, str] | None:
    """``{name: label}`` from a list (label ``"handle"``) or a mapping, validated; ``None`` stays
    ``None`` (one region per moving part, see the module docstring).

    Raises:
        InvalidChoiceError: an unknown link or body name (lists the valid names).
    """
    if names is None:
        return None
    if isinstance(names, str):
        names = [names]
    labels = dict(names) if isinstance(names, Mapping) else {n: "handle" for n in names}
    for n in labels:
        if n not in valid:
            raise InvalidChoiceError(what, n, valid)
    return labels


class ImportedPart:
    """One part as read from a file, before the closed-convention mapping.

    Args:
        name: part name (its first link or body).
        parent: parent part name, None for the base.
        rest: ``(4, 4)`` pose in the parent part frame at file joint value 0 (the file's rest).
        primitives: geometry in the part frame (may be empty).
        links: ``{link or body name: its primitives}`` (for grasp regions).
        mass: kg, or None (density then).
        joint: ``None`` or ``dict(name, type, axis, pos, lower, upper, damping, frictionloss,
            armature, stiffness)`` (axis and pos in the part frame; physics entries may be None).
    """

    def __init__(self, name, parent, rest, primitives, links, mass=None, joint=None):
        self.name, self.parent, self.rest = name, parent, np.asarray(rest, float)
        self.primitives, self.links, self.mass, self.joint = list(primitives), links, mass, joint


def assemble(
    items: list[ImportedPart],
    *,
    category: str,
    name: str,
    labels: dict[str, str] | None,
    overrides: Mapping[str, tuple[float, float]] | None,
    density: float,
    recentre: bool,
    meta: dict,
):
    """Builds the :class:`ArticulatedObject` of imported parts (mapping, physics, regions).

    ``labels`` maps link or body names to region labels; ``None`` gives each moving part one
    region (the oriented box of the whole part, labelled :data:`DEFAULT_REGION_LABEL`).

    Raises:
        InvalidChoiceError: an override for an unknown joint.
        InvalidArgumentError: no movable joint, or a bad range.
    """
    from dataclasses import replace

    from haoi_envs.objects.articulated_object import ArticulatedObject
    from haoi_envs.objects.generators.object_generator import recentre as recentre_parts
    from haoi_envs.objects.joint_spec import JointSpec
    from haoi_envs.objects.part import Part

    overrides = dict(overrides or {})
    jnames = [it.joint["name"] for it in items if it.joint is not None]
    for jn in overrides:
        if jn not in jnames:
            raise InvalidChoiceError("joint in joint_range_override", jn, jnames)
    if not jnames:
        raise InvalidArgumentError(f"{name}: no revolute, continuous or prismatic joint found")
    part_list: list[Part] = []
    joints, joint_map = [], {}
    for it in items:
        rest = it.rest
        if it.joint is not None:
            j = it.joint
            closed, sign, q_max = closed_mapping(
                j["name"], j["type"], j["lower"], j["upper"], overrides.get(j["name"])
            )
            axis = np.asarray(j["axis"], float)
            axis = axis / np.linalg.norm(axis)
            rest = rest @ joint_motion(j["type"], axis, np.asarray(j["pos"], float), closed)
            joint_map[j["name"]] = (closed, sign)
            joints.append(
                JointSpec(j["name"], j["type"], it.name, sign * axis, j["pos"], (0.0, q_max))
            )
        prims = it.primitives or [placeholder()]
        part_list.append(
            Part(
                it.name,
                it.parent,
                rest[:3, 3],
                matrix_to_quat(rest[:3, :3]),
                tuple(prims),
                mass=it.mass,
                density=None if it.mass is not None else density,
                noun="base" if it.parent is None else it.name.replace("_", " "),
            )
        )
    parts = tuple(part_list)
    if recentre:
        parts = recentre_parts(parts)
    probe = ArticulatedObject(category, None, "default", name, parts, tuple(joints), ())
    mp = probe.mass_properties()
    poses = probe.part_poses()
    final_joints = []
    opening = {}  # part -> how its centre of mass moves as q grows (object frame)
    by_name = {it.joint["name"]: it.joint for it in items if it.joint is not None}
    for k, spec in enumerate(joints):
        p = probe.part_index(spec.part)
        com = poses[p, :3, :3] @ mp[p].com + poses[p, :3, 3]
        axis, origin = probe.joint_axis_world(k), probe.joint_origin_world(k)
        opening[spec.part] = axis if spec.type == "prismatic" else np.cross(axis, com - origin)
        phys = default_joint_physics(spec.type, mp[p].mass, com, axis, origin)
        for key in ("damping", "frictionloss", "armature", "stiffness"):
            v = by_name[spec.name].get(key)
            if v is not None and (v > 0 or key == "stiffness"):
                phys[key] = float(v)
        final_joints.append(
            replace(
                spec,
                damping=phys["damping"],
                frictionloss=phys["frictionloss"],
                armature=phys["armature"],
                stiffness=phys.get("stiffness", spec.stiffness),
            )
        )
    b = probe.bounds()
    centre = 0.5 * (b[0] + b[1])
    owner = {ln: it.name for it in items for ln in it.links}
    regions = []
    if labels is None:
        for it in items:
            if it.joint is not None:
                prims = it.primitives or [placeholder()]
                pose, toward = poses[probe.part_index(it.name)], opening[it.name]
                region = obb_region(
                    it.name, it.name, DEFAULT_REGION_LABEL, prims, pose, centre, toward
                )
                regions.append(region)
    for link, label in (labels or {}).items():
        part = owner[link]
        prims = items[[it.name for it in items].index(part)].links[link] or [placeholder()]
        regions.append(obb_region(link, part, label, prims, poses[probe.part_index(part)], centre))
    meta = dict(meta, joint_map=joint_map)
    obj = ArticulatedObject(
        category, None, "default", name, parts, tuple(final_joints), tuple(regions), meta
    )
    obj._part_meshes, obj._mass = probe._part_meshes, probe._mass  # same parts: reuse the caches
    return obj
