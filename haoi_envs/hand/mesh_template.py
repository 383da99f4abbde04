"""The hand's 778-vertex template mesh: 16 closed parts and their skinning weights.

Vertices ``0..147`` form the palm: the surface of a 10 x 6 x 3 lattice (x, y, z) pushed onto a
superellipsoid (exponent 4, a rounded box), then warped so that it spans the heel
(:data:`~haoi_envs.hand.anatomy.PALM_PROXIMAL_X`) to just beyond the knuckle arc, narrows toward
the wrist and sits palmar of the joint plane. Vertices ``148 + 42 (k - 1) ..`` form the segment of
MANO joint ``k`` (1..15): a capsule-like tube of 5 elliptic rings of 8 vertices plus 2 poles, from
0.6 half-breadths behind joint ``k`` to 0.6 half-breadths beyond its child joint (overlapping the
neighbours at the joints), or to the fingertip with a hemispherical pulp. Rings sit at both
joint centres (where the skin blends half and half), mid-segment, and on the end caps. Each part
is a closed, consistently oriented (outward) triangle surface, so inside/outside is defined per
part; the hand is the union of its parts.

Template coordinates are shape-free: a palm vertex is ``palm_scale * PALM_TEMPLATE`` (metres at
the mean shape); a segment vertex is ``J_k + F_k @ (L a + r_y b, r_y y, r_z z)`` with template
``(a, b, y, z)``, segment length ``L``, half breadth ``r_y`` and half thickness ``r_z``.

Skinning (linear blend, at most 2 bones per vertex): a vertex of segment ``k`` follows bone ``k``,
blending into the parent bone within ``h = r_y / 2`` of its proximal joint and into the child
bone within ``h`` of its distal joint (smoothstep, 0.5 / 0.5 at the joint centre); palm vertices
near a finger's MCP blend into that finger's proximal bone the same way. Weights are computed
once at the mean shape.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from haoi_envs.constants import MANO_JOINT_NAMES, MANO_PARENTS, NUM_HAND_VERTICES
from haoi_envs.hand import anatomy

PALM_GRID: tuple[int, int, int] = (10, 6, 3)
"""Lattice points of the palm along x, y, z (surface vertices: 148)."""
PALM_EXPONENT = 4.0
"""Superellipsoid exponent of the palm (2 = ellipsoid, large = box)."""
RING_VERTICES = 8
"""Vertices per ring of a segment tube."""
NUM_RINGS = 5
SEGMENT_VERTICES = NUM_RINGS * RING_VERTICES + 2
"""Vertices per digit segment (42)."""
NUM_PALM_VERTICES = 148
NUM_PARTS = 16

PART_NAMES: tuple[str, ...] = ("palm", *MANO_JOINT_NAMES[1:])
"""Part ``p`` is skinned mainly to MANO joint (bone) ``p``; part 0 is the palm (wrist bone)."""

PALM_SLOT_BONES: tuple[int, ...] = (0, 1, 4, 7, 10)
"""Bones a palm vertex may follow: the wrist and the four finger MCPs."""

# Segment ring stations (a, b, radius factor): x = a L + b r_y.
_MID_RINGS = (
    (0.0, -0.35, 0.81),
    (0.0, 0.0, 1.0),
    (0.5, 0.0, 1.0),
    (1.0, 0.0, 1.0),
    (1.0, 0.35, 0.81),
)
_MID_POLES = ((0.0, -0.6), (1.0, 0.6))
_TIP_RINGS = ((0.0, -0.35, 0.81), (0.0, 0.0, 1.0), (1.0, -1.0, 1.0), (1.0, -0.45, 0.835),
              (1.0, -0.13, 0.49))  # fmt: skip
_TIP_POLES = ((0.0, -0.6), (1.0, 0.0))
_BLEND_HALF_WIDTH = 0.5
"""Blend half-width around a joint, in half-breadths of the segment distal of the joint."""


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _signed_volume(v: np.ndarray, f: np.ndarray) -> float:
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _orient(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    return f if _signed_volume(v, f) > 0 else f[:, ::-1].copy()


def _palm_lattice() -> tuple[np.ndarray, np.ndarray]:
    """Unit-cube surface lattice points (148, 3) in [-1, 1]^3 and outward faces (292, 3)."""
    n = PALM_GRID
    index = -np.ones(n, dtype=np.int64)
    pts: list[list[float]] = []
    for i in range(n[0]):
        for j in range(n[1]):
            for k in range(n[2]):
                if i in (0, n[0] - 1) or j in (0, n[1] - 1) or k in (0, n[2] - 1):
                    index[i, j, k] = len(pts)
                    pts.append([2.0 * i / (n[0] - 1) - 1, 2.0 * j / (n[1] - 1) - 1,
                                2.0 * k / (n[2] - 1) - 1])  # fmt: skip
    faces = []
    for axis in range(3):
        b, c = (axis + 1) % 3, (axis + 2) % 3
        for side in (0, n[axis] - 1):
            for u in range(n[b] - 1):
                for w in range(n[c] - 1):
                    quad = []
                    for du, dw in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        ijk = [0, 0, 0]
                        ijk[axis], ijk[b], ijk[c] = side, u + du, w + dw
                        quad.append(index[tuple(ijk)])
                    tris = [(quad[0], quad[1], quad[2]), (quad[0], quad[2], quad[3])]
                    if side == 0:  # (b, c) is right-handed about +axis: flip on the low side
                        tris = [t[::-1] for t in tris]
                    faces.extend(tris)
    return np.array(pts, dtype=np.float64), np.array(faces, dtype=np.int64)


def _palm_vertices(unit: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """Warps the rounded lattice onto the palm (metres, mean shape)."""
    p = PALM_EXPONENT
    q = unit / (np.abs(unit) ** p).sum(-1, keepdims=True) ** (1.0 / p)
    s, t, w = (q[:, 0] + 1) / 2, (q[:, 1] + 1) / 2, q[:, 2]
    y_ulnar = anatomy.PALM_ULNAR_Y[0] + (anatomy.PALM_ULNAR_Y[1] - anatomy.PALM_ULNAR_Y[0]) * s
    y_radial = anatomy.PALM_RADIAL_Y[0] + (anatomy.PALM_RADIAL_Y[1] - anatomy.PALM_RADIAL_Y[0]) * s
    y = y_ulnar + (y_radial - y_ulnar) * t
    # Distal edge: the knuckle arc, interpolated over the palm's width at the knuckles.
    mcps = joints[list(PALM_SLOT_BONES[1:])]  # index, middle, little, ring
    order = np.argsort(mcps[:, 1])
    ky, kx = mcps[order, 1], mcps[order, 0] + anatomy.PALM_KNUCKLE_MARGIN
    y_end = anatomy.PALM_ULNAR_Y[1] + (anatomy.PALM_RADIAL_Y[1] - anatomy.PALM_ULNAR_Y[1]) * t
    x_max = np.interp(y_end, ky, kx)  # flat beyond the outer knuckles
    x = anatomy.PALM_PROXIMAL_X + (x_max - anatomy.PALM_PROXIMAL_X) * s
    z_lo, z_hi = anatomy.PALM_Z_RANGE
    z = 0.5 * (z_lo + z_hi) + 0.5 * (z_hi - z_lo) * w
    return np.stack([x, y, z], -1)


def _tube(tip: bool) -> tuple[np.ndarray, np.ndarray]:
    """Template (a, b, y, z) of one segment (42, 4) and its faces (80, 3) (unoriented)."""
    rings, poles = (_TIP_RINGS, _TIP_POLES) if tip else (_MID_RINGS, _MID_POLES)
    phi = 2 * np.pi * (np.arange(RING_VERTICES) + 0.5) / RING_VERTICES
    verts = [[poles[0][0], poles[0][1], 0.0, 0.0]]
    for a, b, rho in rings:
        verts.extend([a, b, rho * np.cos(ph), rho * np.sin(ph)] for ph in phi)
    verts.append([poles[1][0], poles[1][1], 0.0, 0.0])
    m = RING_VERTICES
    last = 1 + NUM_RINGS * m
    faces = []
    for j in range(m):
        j1 = (j + 1) % m
        faces.append((0, 1 + j1, 1 + j))
        for r in range(NUM_RINGS - 1):
            a0, a1 = 1 + r * m + j, 1 + r * m + j1
            b0, b1 = a0 + m, a1 + m
            faces.extend([(a0, a1, b1), (a0, b1, b0)])
        c0, c1 = 1 + (NUM_RINGS - 1) * m + j, 1 + (NUM_RINGS - 1) * m + j1
        faces.append((c0, c1, last))
    return np.array(verts), np.array(faces, dtype=np.int64)


def _segment_positions(tmpl: np.ndarray, k: int, sk: dict[str, np.ndarray]) -> np.ndarray:
    """Rest positions (metres) of segment ``k``'s template vertices."""
    length, ry, rz = sk["lengths"][k - 1], sk["half_breadth"][k - 1], sk["half_thickness"][k - 1]
    local = np.stack([length * tmpl[:, 0] + ry * tmpl[:, 1], ry * tmpl[:, 2], rz * tmpl[:, 3]], -1)
    return sk["joints"][k] + local @ anatomy.JOINT_FRAMES[k].T


def _children() -> dict[int, int]:
    return {k: c for c, k in enumerate(MANO_PARENTS) if k > 0}


def _build() -> dict[str, Any]:
    sk = anatomy.mean_skeleton_np()
    unit, palm_faces = _palm_lattice()
    palm = _palm_vertices(unit, sk["joints"])
    palm_faces = _orient(palm, palm_faces)
    children = _children()

    # Palm skin weights: the nearest finger's MCP bone near the distal edge.
    palm_w = np.zeros((NUM_PALM_VERTICES, len(PALM_SLOT_BONES)))
    mcp = sk["joints"][list(PALM_SLOT_BONES[1:])]
    dirs = anatomy.JOINT_FRAMES[list(PALM_SLOT_BONES[1:]), :, 0]
    h = _BLEND_HALF_WIDTH * sk["half_breadth"][[b - 1 for b in PALM_SLOT_BONES[1:]]]
    nearest = np.argmin(np.abs(palm[:, None, 1] - mcp[None, :, 1]), axis=1)
    d = np.einsum("vi,vi->v", palm - mcp[nearest], dirs[nearest])
    w = _smoothstep((d + h[nearest]) / (2 * h[nearest]))
    palm_w[:, 0] = 1 - w
    palm_w[np.arange(NUM_PALM_VERTICES), 1 + nearest] = w

    seg_tmpl, seg_faces, seg_bones, seg_w, rest = [], [], [], [], [palm]
    all_faces = [palm_faces]
    for k in range(1, NUM_PARTS):
        tip = k not in children
        tmpl, faces = _tube(tip)
        pos = _segment_positions(tmpl, k, sk)
        faces = _orient(pos, faces)
        length, ry = sk["lengths"][k - 1], sk["half_breadth"][k - 1]
        x = length * tmpl[:, 0] + ry * tmpl[:, 1]  # along the bone from joint k
        h_prox = _BLEND_HALF_WIDTH * ry
        w_parent = 1 - _smoothstep((x + h_prox) / (2 * h_prox))
        if tip:
            w_child = np.zeros_like(x)
            child = k
        else:
            child = children[k]
            h_dist = _BLEND_HALF_WIDTH * sk["half_breadth"][child - 1]
            w_child = _smoothstep((x - length + h_dist) / (2 * h_dist))
        seg_w.append(np.stack([1 - w_parent - w_child, w_parent, w_child], -1))
        seg_bones.append((k, MANO_PARENTS[k], child))
        seg_tmpl.append(tmpl)
        seg_faces.append(faces)
        offset = NUM_PALM_VERTICES + (k - 1) * SEGMENT_VERTICES
        all_faces.append(faces + offset)
        rest.append(pos)

    part = np.concatenate([np.zeros(NUM_PALM_VERTICES, dtype=np.int64)]
                          + [np.full(SEGMENT_VERTICES, k, dtype=np.int64)
                             for k in range(1, NUM_PARTS)])  # fmt: skip
    vertices = np.concatenate(rest)
    assert vertices.shape[0] == NUM_HAND_VERTICES
    return {
        "palm_template": palm,
        "palm_weights": palm_w,
        "segment_template": np.stack(seg_tmpl),
        "segment_weights": np.stack(seg_w),
        "segment_slot_bones": np.array(seg_bones, dtype=np.int64),
        "faces": np.concatenate(all_faces),
        "part_faces": all_faces,
        "part_of_vertex": part,
        "rest_vertices": vertices,
    }


_T = _build()

PALM_TEMPLATE: np.ndarray = _T["palm_template"]
"""(148, 3) palm vertices at the mean shape, metres (scaled per axis by the shape)."""
PALM_WEIGHTS: np.ndarray = _T["palm_weights"]
"""(148, 5) skin weights of the palm vertices over :data:`PALM_SLOT_BONES`."""
SEGMENT_TEMPLATE: np.ndarray = _T["segment_template"]
"""(15, 42, 4) template ``(a, b, y, z)`` of each segment's vertices (MANO joints 1..15)."""
SEGMENT_WEIGHTS: np.ndarray = _T["segment_weights"]
"""(15, 42, 3) skin weights over each segment's slots (own bone, parent bone, child bone)."""
SEGMENT_SLOT_BONES: np.ndarray = _T["segment_slot_bones"]
"""(15, 3) bones of each segment's slots: own, parent, child (own again for fingertips)."""
FACES: np.ndarray = _T["faces"]
"""(1492, 3) triangles (vertex indices), outward-oriented (counter-clockwise seen from outside)."""
PART_FACES: tuple[np.ndarray, ...] = tuple(_T["part_faces"])
"""16 arrays (F_p, 3): the faces of each part, in global vertex indices."""
PART_OF_VERTEX: np.ndarray = _T["part_of_vertex"]
"""(778,) part (0 palm, k = MANO joint k's segment) of each vertex."""
PART_OF_FACE: np.ndarray = PART_OF_VERTEX[FACES[:, 0]]
"""(1492,) part of each face."""
REST_VERTICES: np.ndarray = _T["rest_vertices"]
"""(778, 3) mean-shape rest vertices, metres (for reference and tests)."""
del _T


def shaped_rest_vertices(skeleton: dict[str, np.ndarray]) -> np.ndarray:
    """Rest vertices (hand frame, flat pose) of a hand with any shape.

    Args:
        skeleton: the rest skeleton as numpy arrays (the fields of
            :class:`~haoi_envs.hand.anatomy.Skeleton`, unbatched: ``joints`` (16, 3),
            ``lengths``, ``half_breadth``, ``half_thickness`` (15,), ``palm_scale`` (3,)).

    Returns:
        (778, 3) vertices, metres (equal to :data:`REST_VERTICES` at the mean shape).
    """
    palm = PALM_TEMPLATE * np.asarray(skeleton["palm_scale"]).reshape(3)
    segments = [_segment_positions(SEGMENT_TEMPLATE[k - 1], k, skeleton) for k in range(1, 16)]
    return np.concatenate([palm, *segments])


def dense_weights() -> np.ndarray:
    """Skin weights of every vertex over the 16 MANO joints (bones).

    Returns:
        (778, 16) weights, each row summing to 1 (column ``b`` is MANO joint ``b``, 0 the wrist).
    """
    w = np.zeros((NUM_HAND_VERTICES, NUM_PARTS))
    w[:NUM_PALM_VERTICES, list(PALM_SLOT_BONES)] = PALM_WEIGHTS
    rows = NUM_PALM_VERTICES + np.arange(15 * SEGMENT_VERTICES).reshape(15, SEGMENT_VERTICES)
    cols = np.broadcast_to(SEGMENT_SLOT_BONES[:, None, :], (15, SEGMENT_VERTICES, 3))
    np.add.at(w, (np.broadcast_to(rows[..., None], cols.shape), cols), SEGMENT_WEIGHTS)
    return w
