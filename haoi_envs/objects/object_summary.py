"""A JSON-friendly summary of an articulated object (``haoi objects show`` reads it)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from haoi_envs.objects.articulated_object import ArticulatedObject


def describe_object(obj: ArticulatedObject) -> dict[str, Any]:
    """The summary of :meth:`~haoi_envs.objects.ArticulatedObject.describe`.

    Args:
        obj: the object.

    Returns:
        Identity (``name``, ``category``, ``instance``, ``variant``, ``joint_type``), extent
        (``size_m`` (3,), ``bounds_m`` (2, 3), m), masses (``mass_kg``, ``masses`` per part, kg),
        ``parts``, ``joints`` (object-frame axis and origin at q = 0, range rad or m, physics)
        and ``grasp_regions`` (object-frame centre m and approach at q = 0), rounded to 4
        decimals.
    """
    mp = obj.mass_properties()
    poses = obj.part_poses()
    names = obj.part_names
    regions = []
    for r in obj.grasp_regions:
        t = poses[names.index(r.part)]
        regions.append(
            {
                "name": r.name,
                "part": r.part,
                "label": r.label,
                "center": (t[:3, :3] @ r.center + t[:3, 3]).round(4).tolist(),
                "half_extents": r.half_extents.round(4).tolist(),
                "approach": (t[:3, :3] @ r.approach).round(4).tolist(),
            }
        )
    return {
        "name": obj.name,
        "category": obj.category,
        "instance": obj.instance,
        "variant": obj.variant,
        "joint_type": obj.joint_type,
        "size_m": obj.size_m.round(4).tolist(),
        "bounds_m": obj.bounds().round(4).tolist(),
        "mass_kg": round(obj.total_mass, 4),
        "masses": {p.name: round(m.mass, 4) for p, m in zip(obj.parts, mp, strict=True)},
        "parts": [
            {"name": p.name, "noun": p.noun, "parent": p.parent, "mass_kg": round(m.mass, 4)}
            for p, m in zip(obj.parts, mp, strict=True)
        ],
        "joints": [
            {
                "name": j.name,
                "type": j.type,
                "part": j.part,
                "axis": obj.joint_axis_world(k).round(4).tolist(),
                "origin": obj.joint_origin_world(k).round(4).tolist(),
                "range": [round(v, 4) for v in j.range],
                "damping": j.damping,
                "frictionloss": j.frictionloss,
                "armature": j.armature,
            }
            for k, j in enumerate(obj.joints)
        ],
        "grasp_regions": regions,
    }
