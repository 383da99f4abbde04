"""Import of MJCF articulated objects.

The file is compiled with MuJoCo (so defaults, ``childclass``, ``fromto`` and Euler angles are
resolved the way MuJoCo resolves them) and read back from the ``MjModel``. Supported: bodies with
no joint (merged into their parent's part; jointless bodies attached to the world form the base) or
one ``hinge`` / ``slide`` joint (ball joints, and bodies with several joints, are errors; a free
joint of a body attached to the world, as of an object resting on a table in a scene, is dropped
with a warning and ``obj.meta["fixed_base"]``: the body becomes part of the fixed base, where the
file places it); geoms ``box``, ``cylinder``, ``capsule``, ``sphere`` and ``mesh`` (mesh files are
re-read with trimesh, placed with MuJoCo's mesh offset undone). When the model has collision geoms
(``contype`` or ``conaffinity`` non-zero) only those are used, otherwise all geoms; geoms of the
worldbody itself (floors) are ignored, as are planes. Part masses are MuJoCo's body masses. Joint
damping, frictionloss, armature and stiffness are kept when non-zero, else the defaults of
:mod:`haoi_envs.objects.import_common`; ranges follow that module's closed-convention mapping
(``ref`` is honoured: file values are joint positions). With ``recentre`` (default) the object is
shifted so its closed footprint is centred on the origin and its bottom is at z = 0.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping

import numpy as np

from haoi_envs.errors import InvalidArgumentError
from haoi_envs.objects.articulated_object import ArticulatedObject
from haoi_envs.objects.import_common import (
    DEFAULT_DENSITY,
    ImportedPart,
    assemble,
    joint_motion,
    note_fixed_base,
    primitive_from_pose,
    read_xml,
    region_labels,
)
from haoi_envs.objects.transforms import invert_pose, pose_matrix


def _mesh_dir(path: str, root: ET.Element) -> str:
    """The folder MuJoCo resolves relative mesh files against (``root``: the file's root)."""
    base = os.path.dirname(path)
    comp = root.find("compiler")
    if comp is not None:
        d = comp.get("meshdir") or comp.get("assetdir")
        if d:
            return d if os.path.isabs(d) else os.path.join(base, d)
    return base


def load_mjcf(
    path: str | os.PathLike,
    graspable_bodies: list[str] | Mapping[str, str] | None = None,
    category: str = "custom",
    joint_range_override: Mapping[str, tuple[float, float]] | None = None,
    *,
    recentre: bool = True,
    name: str | None = None,
) -> ArticulatedObject:
    """Loads an MJCF articulated object.

    Args:
        path: the ``.xml`` file.
        graspable_bodies: body names whose oriented bounding boxes become grasp regions
            (label ``"handle"``), or a mapping ``{body: label}``; ``None``: one region per moving
            part (see :mod:`haoi_envs.objects.import_common`).
        category: the object's category.
        joint_range_override: ``{joint: (closed, open)}`` in file joint values (rad or m).
        recentre: shift so the closed footprint is centred and the bottom is at z = 0.
        name: object name (default: the model name).

    Raises:
        InvalidChoiceError: an unknown graspable body (lists the bodies) or override joint.
        InvalidArgumentError: unsupported joints or geoms, no movable joint, or a file that is
            not XML, not MJCF, or that MuJoCo cannot compile (its reason, on one line).

    Warns:
        UserWarning: a free root joint was dropped and the base fixed (``obj.meta["fixed_base"]``).
    """
    import mujoco
    import trimesh

    path = os.path.abspath(os.fspath(path))
    xml_root = read_xml(path, "MJCF")
    if xml_root.tag != "mujoco":
        raise InvalidArgumentError(
            f"{path}: an MJCF file's root element is <mujoco>, found <{xml_root.tag}>"
            + (" (a URDF file: use load_urdf)" if xml_root.tag == "robot" else "")
        )
    try:
        m = mujoco.MjModel.from_xml_path(path)
    except ValueError as e:
        reason = " ".join(str(e).split())
        raise InvalidArgumentError(f"{path}: MuJoCo cannot compile it: {reason}") from None
    mesh_dir = _mesh_dir(path, xml_root)

    def nm(kind, i, fallback):
        s = mujoco.mj_id2name(m, kind, i)
        return s if s else fallback

    body_names = [nm(mujoco.mjtObj.mjOBJ_BODY, b, f"body{b}") for b in range(m.nbody)]
    labels = region_labels(graspable_bodies, "graspable body", body_names[1:])
    collide = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
    use = collide if collide[m.geom_bodyid > 0].any() else np.ones(m.ngeom, bool)
    cache: dict = {}

    def body_prims(b: int, t_part_body: np.ndarray) -> list:
        prims = []
        for g in np.flatnonzero((m.geom_bodyid == b) & use):
            gt, size = int(m.geom_type[g]), m.geom_size[g]
            pose = t_part_body @ pose_matrix(m.geom_pos[g], m.geom_quat[g])
            if gt == mujoco.mjtGeom.mjGEOM_PLANE:
                continue
            if gt == mujoco.mjtGeom.mjGEOM_BOX:
                prims.append(primitive_from_pose("box", size, pose))
            elif gt in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
                kind = "cylinder" if gt == mujoco.mjtGeom.mjGEOM_CYLINDER else "capsule"
                prims.append(primitive_from_pose(kind, size[:2], pose))
            elif gt == mujoco.mjtGeom.mjGEOM_SPHERE:
                prims.append(primitive_from_pose("sphere", size[:1], pose))
            elif gt == mujoco.mjtGeom.mjGEOM_MESH:
                k = int(m.geom_dataid[g])
                adr = int(m.mesh_pathadr[k])
                rel = m.paths[adr:].split(b"\0", 1)[0].decode() if adr >= 0 else ""
                if not rel:
                    raise InvalidArgumentError(f"mesh {k} of geom {g} has no file (inline mesh)")
                file = rel if os.path.isabs(rel) else os.path.join(mesh_dir, rel)
                scale = np.asarray(m.mesh_scale[k], float)
                if (file, tuple(scale)) not in cache:
                    mesh = trimesh.load(file, force="mesh")
                    mesh.apply_transform(np.diag([*scale, 1.0]))
                    cache[file, tuple(scale)] = mesh
                file_pose = pose @ invert_pose(pose_matrix(m.mesh_pos[k], m.mesh_quat[k]))
                prims.append(
                    primitive_from_pose(
                        "mesh",
                        scale,
                        file_pose,
                        mesh_file=os.path.abspath(file),
                        mesh=cache[file, tuple(scale)],
                    )
                )
            else:
                raise InvalidArgumentError(
                    f"geom {nm(mujoco.mjtObj.mjOBJ_GEOM, g, g)!r}: unsupported type {gt} "
                    "(box, cylinder, capsule, sphere, mesh)"
                )
        return prims

    items: dict[int, ImportedPart] = {}  # part root body -> part
    part_of: dict[int, tuple[int, np.ndarray]] = {0: (0, np.eye(4))}
    base = ImportedPart("base", None, np.eye(4), [], {}, mass=0.0)
    items[0] = base
    freed = []
    for b in range(1, m.nbody):
        parent = int(m.body_parentid[b])
        root, t_parent = part_of[parent]
        # a free body's pose at qpos0 is its pos and quat in the file, in the world frame
        t_local = pose_matrix(m.body_pos[b], m.body_quat[b])
        nj = int(m.body_jntnum[b])
        free = nj == 1 and int(m.jnt_type[m.body_jntadr[b]]) == mujoco.mjtJoint.mjJNT_FREE
        if free and parent == 0:
            freed.append(nm(mujoco.mjtObj.mjOBJ_JOINT, int(m.body_jntadr[b]), body_names[b]))
            nj = 0
        if nj > 1:
            raise InvalidArgumentError(f"body {body_names[b]!r} has {nj} joints (one supported)")
        if nj == 0:
            part_of[b] = (root, t_parent @ t_local)
            item = items[root]
        else:
            j = int(m.body_jntadr[b])
            jt = int(m.jnt_type[j])
            if jt not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                kind = "free" if jt == mujoco.mjtJoint.mjJNT_FREE else "ball"
                raise InvalidArgumentError(
                    f"body {body_names[b]!r}: {kind} joint not supported (hinge and slide; a free "
                    "joint only on a body attached to the world, whose base is then fixed)"
                )
            jtype = "revolute" if jt == mujoco.mjtJoint.mjJNT_HINGE else "prismatic"
            ref = float(m.qpos0[m.jnt_qposadr[j]])
            lo, hi = (float(v) for v in m.jnt_range[j]) if m.jnt_limited[j] else (None, None)
            d = int(m.jnt_dofadr[j])
            axis, jpos = np.asarray(m.jnt_axis[j], float), np.asarray(m.jnt_pos[j], float)
            # the body pose is given at qpos0 = ref; the part's rest is the pose at joint value 0
            rest = t_parent @ t_local @ joint_motion(jtype, axis, jpos, -ref)
            spec = {
                "name": nm(mujoco.mjtObj.mjOBJ_JOINT, j, f"joint{j}"),
                "type": jtype,
                "axis": axis,
                "pos": jpos,
                "lower": lo,
                "upper": hi,
                "damping": float(m.dof_damping[d]),
                "frictionloss": float(m.dof_frictionloss[d]),
                "armature": float(m.dof_armature[d]),
                "stiffness": float(m.jnt_stiffness[j]),
            }
            parent_name = items[root].name
            item = ImportedPart(body_names[b], parent_name, rest, [], {}, mass=0.0, joint=spec)
            items[b] = item
            part_of[b] = (b, np.eye(4))
        prims = body_prims(b, part_of[b][1])
        item.links[body_names[b]] = prims
        item.primitives += prims
        item.mass += float(m.body_mass[b])
    meta = {"source": path, "format": "mjcf"}
    note_fixed_base(path, freed, meta)
    ordered = list(items.values())
    for it in ordered:
        if not it.mass or it.mass <= 0:
            it.mass = None
    return assemble(
        ordered,
        category=category,
        name=name or os.path.splitext(os.path.basename(path))[0],
        labels=labels,
        overrides=joint_range_override,
        density=DEFAULT_DENSITY,
        recentre=recentre,
        meta=meta,
    )
