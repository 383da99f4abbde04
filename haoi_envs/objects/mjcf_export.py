"""MJCF export of an :class:`~haoi_envs.objects.articulated_object.ArticulatedObject`.

The fragment's worldbody holds one body per part, named ``f"{prefix}{part.name}"``, nested as the
part tree; the base body has no joint, so it is fixed to the world at the object frame (= world
frame). Each non-base body carries its hinge (revolute) or slide (prismatic) joint named
``f"{prefix}{joint.name}"`` with range, damping, frictionloss (with the notes' solreffriction and
solimpfriction), armature and spring, and an explicit ``<inertial>`` from the part's mass
properties. Every primitive becomes a collision geom ``f"{prefix}{part.name}/{k}"`` in the
object collision class (``OBJECT_CONTYPE``/``OBJECT_CONAFFINITY``, ``CONTACT_DEFAULTS``) through
the default class ``f"{prefix}default"``; mesh primitives reference mesh assets with absolute
file paths (MuJoCo collides with their convex hulls). Each grasp region becomes a box site
``f"{prefix}grasp_{region.name}"`` whose z axis is the approach direction.

:func:`object_spec` is the same MJCF without a prefix as a ``mujoco.MjSpec``, the object's
:class:`~haoi_envs.scene.SceneElement` spec (scenes attach it under
:data:`~haoi_envs.mjcf.OBJECT_PREFIX`); ``fragment_mjcf(object_mjcf(obj))`` is the standalone
MJCF document for users.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from haoi_envs.errors import InvalidArgumentError
from haoi_envs.mjcf import (
    CONTACT_DEFAULTS,
    OBJECT_CONAFFINITY,
    OBJECT_CONTYPE,
    OBJECT_PREFIX,
    MjcfFragment,
)
from haoi_envs.objects.joint_spec import SOLIMP_FRICTION, SOLREF_FRICTION
from haoi_envs.scene import fragment_spec

if TYPE_CHECKING:
    from haoi_envs.objects.articulated_object import ArticulatedObject

SITE_GROUP = 4
"""Geom group of grasp-region sites (hidden in the default viewer)."""

SITE_RGBA = "0.1 0.9 0.2 0.35"
MJCF_TYPES = {
    "box": "box",
    "cylinder": "cylinder",
    "capsule": "capsule",
    "sphere": "sphere",
    "mesh": "mesh",
}
JOINT_TYPES_MJCF = {"revolute": "hinge", "prismatic": "slide"}


def fmt(values) -> str:
    """Space-separated numbers with enough digits for 1e-9 round trips."""
    return " ".join(f"{float(v):.12g}" for v in np.ravel(values))


def object_mjcf(obj: ArticulatedObject, prefix: str = OBJECT_PREFIX) -> MjcfFragment:
    """Builds the MJCF fragment of ``obj`` (see the module docstring).

    Args:
        obj: the object.
        prefix: prepended to every name (bodies, joints, geoms, sites, assets, classes).

    Returns:
        The fragment, for :func:`haoi_envs.mjcf.compose_scene`.
    """
    cls = f"{prefix}default"
    default = (
        f'<default class="{cls}">'
        f'<geom contype="{OBJECT_CONTYPE}" conaffinity="{OBJECT_CONAFFINITY}" {CONTACT_DEFAULTS}/>'
        f'<joint limited="true" solreffriction="{fmt(SOLREF_FRICTION)}" '
        f'solimpfriction="{fmt(SOLIMP_FRICTION)}"/>'
        f'<site type="box" group="{SITE_GROUP}" rgba="{SITE_RGBA}"/>'
        "</default>"
    )
    mass = obj.mass_properties()
    joint_of = {j.part: j for j in obj.joints}
    regions_of: dict[str, list] = {}
    for r in obj.grasp_regions:
        regions_of.setdefault(r.part, []).append(r)
    children: dict[str | None, list[int]] = {}
    for i, p in enumerate(obj.parts):
        children.setdefault(p.parent, []).append(i)
    assets: list[str] = []

    def body(i: int, depth: int) -> str:
        p = obj.parts[i]
        mp = mass[i]
        ind = "  " * depth
        attrs = f'name="{prefix}{p.name}" pos="{fmt(p.pos)}" quat="{fmt(p.quat_wxyz)}"'
        if i == 0:
            attrs += f' childclass="{cls}"'
        inr = mp.inertia
        lines = [
            f"{ind}<body {attrs}>",
            f'{ind}  <inertial pos="{fmt(mp.com)}" mass="{mp.mass:.12g}" fullinertia="'
            f'{fmt([inr[0, 0], inr[1, 1], inr[2, 2], inr[0, 1], inr[0, 2], inr[1, 2]])}"/>',
        ]
        j = joint_of.get(p.name)
        if j is not None:
            lines.append(
                f'{ind}  <joint name="{prefix}{j.name}" type="{JOINT_TYPES_MJCF[j.type]}" '
                f'axis="{fmt(j.axis)}" pos="{fmt(j.pos)}" range="{fmt(j.range)}" '
                f'damping="{j.damping:.12g}" frictionloss="{j.frictionloss:.12g}" '
                f'armature="{j.armature:.12g}" stiffness="{j.stiffness:.12g}" '
                f'springref="{j.springref:.12g}"/>'
            )
        for k, prim in enumerate(p.primitives):
            rgba = fmt(prim.rgba if prim.rgba is not None else p.rgba)
            gname = f"{prefix}{p.name}/{k}"
            extra = ""
            if prim.kind == "mesh":
                mname = f"{prefix}{p.name}/mesh{k}"
                if prim.mesh_file is None:
                    raise InvalidArgumentError(
                        f"part {p.name!r}: mesh primitive {k} has no mesh_file for the MJCF asset"
                    )
                path = os.path.abspath(prim.mesh_file)
                assets.append(
                    f'<mesh name="{mname}" file="{path}" scale="{fmt(prim.size)}" inertia="shell"/>'
                )
                extra = f' mesh="{mname}"'
            else:
                extra = f' size="{fmt(prim.size)}"'
            lines.append(
                f'{ind}  <geom name="{gname}" type="{MJCF_TYPES[prim.kind]}"{extra} '
                f'pos="{fmt(prim.pos)}" quat="{fmt(prim.quat_wxyz)}" rgba="{rgba}"/>'
            )
        for r in regions_of.get(p.name, []):
            lines.append(
                f'{ind}  <site name="{prefix}grasp_{r.name}" pos="{fmt(r.center)}" '
                f'quat="{fmt(r.quat_wxyz)}" size="{fmt(r.half_extents)}"/>'
            )
        for c in children.get(p.name, []):
            lines.append(body(c, depth + 1))
        lines.append(f"{ind}</body>")
        return "\n".join(lines)

    world = body(0, 0)
    return MjcfFragment(worldbody=world, asset="\n".join(assets), default=default)


def object_spec(obj: ArticulatedObject) -> mujoco.MjSpec:
    """The object as a spec whose names carry no prefix (the model name is ``obj.name``).

    Args:
        obj: the object.

    Returns:
        The uncompiled spec, to attach with :func:`haoi_envs.scene.attach`.
    """
    return fragment_spec(object_mjcf(obj, prefix=""), model_name=obj.name)
