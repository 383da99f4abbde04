"""The hand's 778-vertex template mesh as a MuJoCo skin, deformed by the MJCF hand's bodies.

A MuJoCo ``<skin>`` (in the MJCF ``<deformable>`` section) is a visual-only mesh that the
renderer deforms by linear blend skinning: every vertex ``v`` has weights ``w_b`` over bone bodies
``b``, each bone a bind pose ``(p_b, Q_b)`` (its world pose in the configuration where the
vertices are given), and at run time

    v' = sum_b w_b (X_b Q_b^T (v - p_b) + x_b) / sum_b w_b

with ``(x_b, X_b)`` the body's current world pose (``data.xpos``, ``data.xmat``). It adds no geom,
mass or contact: physics is untouched.

Bones (:func:`hand_skin`): MANO joint ``b`` of the template's weights
(:func:`~haoi_envs.hand.mesh_template.dense_weights`) is the MJCF body that joint's frame moves,
``{prefix}palm`` for the wrist (0) and ``{prefix}{MANO_JOINT_NAMES[b]}`` for the digits (the same
16 bodies as :attr:`~haoi_envs.hand.mjcf.HandMjcf.body_names`). The vertices are the shaped
template in the flat rest pose with the wrist at the origin (the unmounted hand at qpos 0), so
the bind pose of bone ``b`` is ``p_b = J_b`` (its rest joint centre) and ``Q_b =``
:data:`~haoi_envs.hand.anatomy.JOINT_FRAMES` ``[b]`` (the digit bodies carry their digit's rest
frame). A mount above the hand does not matter: the bind poses and vertices only define each
vertex's coordinates in its bones' frames.

Equality with :class:`~haoi_envs.hand.model.ManoLikeHand`: the torch model's joint transforms are
rest-aligned, ``[R_b | t_b]`` with ``R_b = I`` at rest, while the MJCF body's world rotation is
``X_b = R_b Q_b``, so ``X_b Q_b^T = R_b`` and MuJoCo's skin reproduces the torch vertices exactly
(up to float32 storage) at every pose the MJCF joints represent, i.e. every
:func:`~haoi_envs.hand.hinges.hinges_to_pose` pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from haoi_envs.constants import MANO_JOINT_NAMES
from haoi_envs.errors import InvalidArgumentError
from haoi_envs.geometry.rotations import matrix_to_quat_wxyz_np, quat_wxyz_to_matrix_np
from haoi_envs.hand import anatomy, mesh_template

SKIN_RGBA: tuple[float, float, float, float] = (0.89, 0.71, 0.60, 1.0)
"""Colour of the rendered skin: a light skin tone (RGBA, 0..1)."""
SKIN_DEBUG_ALPHA = 0.35
"""Skin opacity when the collision geoms are shown too (so they are seen through it)."""
SKIN_GROUP = 0
"""Visual group of the skin (rendered by default)."""


@dataclass(frozen=True)
class HandSkin:
    """The skin of one hand shape, in MANO joint (bone) order.

    Attributes:
        vertices: (778, 3) bind-pose vertices: the flat rest hand, wrist at the origin, metres.
        faces: (1492, 3) outward-oriented triangles (vertex indices).
        weights: (778, 16) skin weights over the 16 bones, each row summing to 1.
        bind_pos: (16, 3) bone bind positions (rest joint centres), metres.
        bind_quat: (16, 4) bone bind orientations (rest joint frames), unit quaternions (w, x, y,
            z).
    """

    vertices: np.ndarray
    faces: np.ndarray
    weights: np.ndarray
    bind_pos: np.ndarray
    bind_quat: np.ndarray


def bone_body_names(prefix: str = "hand/") -> tuple[str, ...]:
    """The MJCF body of each of the 16 bones, in MANO joint order (the wrist's is the palm).

    Args:
        prefix: the hand's name prefix.

    Returns:
        16 body names.
    """
    return (f"{prefix}palm", *(prefix + n for n in MANO_JOINT_NAMES[1:]))


def hand_skin(shape: np.ndarray | None = None) -> HandSkin:
    """The skin of a hand shape.

    Args:
        shape: (10,) shape parameters (``None``: the adult mean hand).

    Returns:
        The :class:`HandSkin`.

    Raises:
        InvalidArgumentError: ``shape`` is not (10,).
    """
    s = np.zeros(anatomy.NUM_SHAPE) if shape is None else np.asarray(shape, dtype=np.float64)
    if s.shape != (anatomy.NUM_SHAPE,):
        raise InvalidArgumentError(f"shape: expected shape ({anatomy.NUM_SHAPE},), got {s.shape}")
    sk = anatomy.rest_skeleton(torch.as_tensor(s))
    skeleton = {k: getattr(sk, k).numpy() for k in anatomy.Skeleton.__dataclass_fields__}
    return HandSkin(
        vertices=mesh_template.shaped_rest_vertices(skeleton),
        faces=mesh_template.FACES.copy(),
        weights=mesh_template.dense_weights(),
        bind_pos=np.asarray(skeleton["joints"], dtype=np.float64).reshape(16, 3).copy(),
        bind_quat=matrix_to_quat_wxyz_np(anatomy.JOINT_FRAMES),
    )


def _nums(xs: np.ndarray, fmt: str) -> str:
    return " ".join(format(x, fmt) for x in np.asarray(xs).reshape(-1).tolist())


def skin_xml(
    skin: HandSkin,
    name: str,
    bodies: tuple[str, ...],
    rgba: tuple[float, float, float, float] = SKIN_RGBA,
    group: int = SKIN_GROUP,
) -> str:
    """The MJCF ``<skin>`` element (a child of ``<deformable>``) of a hand skin.

    Args:
        skin: the skin.
        name: the skin's (prefixed) name.
        bodies: 16 bone body names in MANO joint order (:func:`bone_body_names`).
        rgba: colour and opacity, 0..1.
        group: visual group.

    Returns:
        The XML text. Numbers are written with 9 significant digits (float32 round trip, which
        is what MuJoCo stores).
    """
    bones = []
    for b, body in enumerate(bodies):
        ids = np.flatnonzero(skin.weights[:, b] > 0.0)
        if ids.size == 0:
            continue
        bones.append(
            f'<bone body="{body}" bindpos="{_nums(skin.bind_pos[b], ".9g")}" '
            f'bindquat="{_nums(skin.bind_quat[b], ".9g")}" vertid="{_nums(ids, "d")}" '
            f'vertweight="{_nums(skin.weights[ids, b], ".9g")}"/>'
        )
    return (
        f'<skin name="{name}" rgba="{_nums(np.asarray(rgba), ".4g")}" group="{group}" '
        f'vertex="{_nums(skin.vertices, ".9g")}" face="{_nums(skin.faces, "d")}">\n'
        + "\n".join(bones)
        + "\n</skin>"
    )


def blend_vertices(skin: HandSkin, xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    """Linear blend skinning of the skin by its bones' world poses, as MuJoCo computes it.

    Args:
        skin: the skin.
        xpos: (16, 3) world positions of the bone bodies (MANO joint order), metres.
        xmat: (16, 3, 3) (or (16, 9)) world rotations of the bone bodies.

    Returns:
        (778, 3) skinned vertices, world frame, metres.
    """
    xmat = np.asarray(xmat, dtype=np.float64).reshape(16, 3, 3)
    rel = xmat @ quat_wxyz_to_matrix_np(skin.bind_quat).transpose(0, 2, 1)  # (16, 3, 3)
    local = skin.vertices[None] - skin.bind_pos[:, None]  # (16, 778, 3)
    posed = np.einsum("bij,bvj->bvi", rel, local) + np.asarray(xpos)[:, None]
    w = skin.weights
    return np.einsum("vb,bvi->vi", w, posed) / w.sum(1, keepdims=True)
