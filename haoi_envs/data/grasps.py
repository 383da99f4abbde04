"""Grasp points on graspable regions and closed-form MANO-like grasps for them.

Per instance, grasp points are sampled uniformly (area-weighted) on the surface inside the grasp
regions of the movable parts. For each point a grasp is planned in closed form from the region's
frame and a strategy per region type (``shared/notes/contact-physics.md``: hook lid edges, wrap
bars, palm-push to close, pinch small parts):

* ``hook``: palm a few millimetres above the face next to the edge, fingers reaching past the edge
  and curling round it (opening lids, doors by their edge, drawers by their top edge);
* ``wrap``: palm facing a bar, four fingers curling round it, thumb out of the way (handles);
* ``push``: flat palm on the part's outer face (closing by an edge region);
* ``pinch``: thumb and index tips closing on the part from both sides (small parts, and across the
  wall of a scissors' finger ring).

A plan holds the wrist pose at the start state, an open and a closed finger pose (the fingers
close onto the surface in the simulator, see :mod:`haoi_envs.data.synthesis`), the approach
direction and a clearance direction: the simulator backs the open hand off along it until
MuJoCo's collision detection reports no penetration, so no grasp starts inside the object.

Frames: the grasp-region frame (``GraspRegion``: z = approach) gives ``a`` (approach, outward),
``e`` (the edge or bar direction: the region's longer in-plane axis) and ``n`` (the face normal of
hooks and pushes: the other in-plane axis, signed toward the object's open side, up or front).
Hand frame (``haoi_envs.constants``): x toward the fingers, y toward the thumb, z dorsal.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from haoi_envs.errors import InvalidArgumentError, check_choice

STRATEGIES = ("hook", "wrap", "push", "pinch")
DEFAULT_GRASPS_PER_INSTANCE = 200
GRASP_CLOUD_POINTS = 8192
"""Surface points sampled per instance to draw grasp points from."""
EDGE_LABELS = ("front edge", "corner", "front end", "top edge", "side edge", "edge", "rim")
BAR_LABELS = ("handle", "front bar", "bar", "top")
RING_LABELS = ("finger ring", "ring")
PINCH_LABELS = ("tip", "middle", "front end")

_D = math.pi / 180.0


def _hinges(**deg: float) -> np.ndarray:
    from haoi_envs.hand import HINGE_NAMES

    v = np.zeros(len(HINGE_NAMES))
    for k, val in deg.items():
        v[HINGE_NAMES.index(k)] = val * _D
    return v


def _curl(mcp: float, pip: float, dip: float, fingers=("index", "middle", "ring", "little"),
          **extra: float) -> np.ndarray:  # fmt: skip
    kw = dict(extra)
    for f in fingers:
        kw.update({f"{f}_mcp_flex": mcp, f"{f}_pip_flex": pip, f"{f}_dip_flex": dip})
    return _hinges(**kw)


@functools.lru_cache(maxsize=1)
def finger_poses() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Open and closed finger hinges (21,), rad, per strategy.

    Closed poses lie beyond the contact pose: in the simulator the fingers stop on the surface
    and the remaining servo error squeezes.
    """
    tucked = dict(ring_mcp_flex=90, ring_pip_flex=100, ring_dip_flex=80, little_mcp_flex=90,
                  little_pip_flex=100, little_dip_flex=80)  # fmt: skip
    pinch_open = _hinges(thumb_cmc_abd=25.8, thumb_cmc_flex=11.9, thumb_cmc_rot=28.5,
                         thumb_mcp_flex=5.0, thumb_ip_flex=5.0, index_mcp_flex=25.0,
                         index_pip_flex=25.0, index_dip_flex=10.0, middle_mcp_flex=90,
                         middle_pip_flex=100, middle_dip_flex=80, **tucked)  # fmt: skip
    pinch_closed = _hinges(thumb_cmc_abd=14.5, thumb_cmc_flex=24.2, thumb_cmc_rot=24.0,
                           thumb_mcp_flex=30.0, thumb_ip_flex=28.0, index_mcp_flex=70.0,
                           index_pip_flex=62.0, index_dip_flex=30.0, middle_mcp_flex=90,
                           middle_pip_flex=100, middle_dip_flex=80, **tucked)  # fmt: skip
    return {
        "hook": (_curl(0, 5, 5), _curl(40, 80, 40)),
        "wrap": (_curl(5, 5, 5), _curl(75, 95, 65)),
        "push": (_curl(5, 5, 5), _curl(10, 10, 5)),
        "pinch": (pinch_open, pinch_closed),
    }


@functools.lru_cache(maxsize=1)
def _hand_geometry() -> dict[str, np.ndarray]:
    """Keypoints (21, 3) in the hand frame for each strategy's open and closed pose (mean hand)."""
    import mujoco

    from haoi_envs.hand import build_hand_element
    from haoi_envs.mjcf import SceneOptions
    from haoi_envs.scene import compose_model

    element, h = build_hand_element()
    m = compose_model([element], SceneOptions(floor=False))
    d = mujoco.MjData(m)
    sid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in h.site_names]
    out = {}
    for name, (o, c) in finger_poses().items():
        for tag, hv in (("open", o), ("closed", c)):
            d.qpos[:] = 0.0
            d.qpos[6:] = hv
            mujoco.mj_kinematics(m, d)
            out[f"{name}_{tag}"] = d.site_xpos[sid].copy()
    return out


def pinch_centre() -> np.ndarray:
    """(3,) where the thumb and index tips meet in the closed pinch, hand frame, m."""
    k = _hand_geometry()["pinch_closed"]
    return 0.5 * (k[4] + k[8])


def pinch_axis() -> np.ndarray:
    """(3,) unit thumb-to-index direction of the open pinch, hand frame."""
    k = _hand_geometry()["pinch_open"]
    v = k[8] - k[4]
    return v / np.linalg.norm(v)


@dataclass(frozen=True)
class RegionFrame:
    """The frame of one grasp region in the object frame at the start state.

    Attributes:
        centre: (3,) region centre, m.
        approach: (3,) a, unit, outward (where the hand comes from).
        edge: (3,) e, unit, the edge or bar direction.
        normal: (3,) n, unit, face normal of hooks and pushes (perpendicular to a and e).
        half_extents: (3,) along (e, n, a), m.
    """

    centre: np.ndarray
    approach: np.ndarray
    edge: np.ndarray
    normal: np.ndarray
    half_extents: np.ndarray


OPEN_SIDE = np.array([1.0, 0.0, 1.0]) / math.sqrt(2.0)
"""Preferred face-normal direction at q = 0: up and toward the front (+x)."""


def region_frame(obj, region, q: np.ndarray, thin: bool = False) -> RegionFrame:
    """The region's frame at joint state ``q`` (its axes chosen at q = 0, then moved).

    Args:
        obj: the articulated object.
        region: the grasp region.
        q: (J,) joint state.
        thin: take the normal along the region's thinner in-plane axis (pinches close across
            it); otherwise along the shorter axis only when the two differ clearly, else the one
            facing the open side.
    """
    P0 = obj.part_pose(region.part, None)
    R_r = region.rotation  # part frame; columns x_r, y_r, z_r (= approach)
    he = np.asarray(region.half_extents)
    axes = [(R_r[:, 0], he[0]), (R_r[:, 1], he[1])]
    if thin or max(he[0], he[1]) > 2.0 * min(he[0], he[1]):
        e_axis, n_axis = sorted(axes, key=lambda t: -t[1])
    else:
        # Similar extents: the normal is the axis that points most to the open side at q = 0.
        score = [abs((P0[:3, :3] @ ax) @ OPEN_SIDE) for ax, _ in axes]
        n_axis, e_axis = (axes[0], axes[1]) if score[0] >= score[1] else (axes[1], axes[0])
    n_local = n_axis[0] if (P0[:3, :3] @ n_axis[0]) @ OPEN_SIDE >= 0 else -n_axis[0]
    P = obj.part_pose(region.part, q)
    R = P[:3, :3]
    return RegionFrame(
        centre=R @ region.center + P[:3, 3],
        approach=R @ R_r[:, 2],
        edge=R @ e_axis[0],
        normal=R @ n_local,
        half_extents=np.array([e_axis[1], n_axis[1], he[2]]),
    )


def strategy_for(label: str, task: str) -> str:
    """The grasp strategy of a region label for a task (see the module docstring)."""
    check_choice("task", task, ("open", "close"))
    if label in BAR_LABELS:
        return "wrap"
    if label in PINCH_LABELS or label in RING_LABELS:
        return "pinch"
    return "hook" if task == "open" else "push"


@dataclass(frozen=True)
class GraspPoint:
    """A sampled grasp point.

    Attributes:
        point_local: (3,) the point in its part's frame, m.
        normal_local: (3,) outward surface normal there, part frame.
        part: part name.
        region: index into ``obj.grasp_regions``.
    """

    point_local: np.ndarray
    normal_local: np.ndarray
    part: str
    region: int


def movable_regions(obj) -> list[int]:
    """Indices of the grasp regions on parts that a joint moves."""
    moved = {j.part for j in obj.joints}
    return [k for k, r in enumerate(obj.grasp_regions) if r.part in moved]


def sample_grasp_points(obj, n: int = DEFAULT_GRASPS_PER_INSTANCE, seed: int = 0
                        ) -> list[GraspPoint]:  # fmt: skip
    """Samples grasp points uniformly on the graspable surface of the movable parts.

    Args:
        obj: the articulated object.
        n: number of points.
        seed: sampling seed.

    Returns:
        ``n`` points (with repeats only if the surface holds fewer candidates).

    Raises:
        InvalidArgumentError: ``n`` < 1, or the object has no graspable movable surface.
    """
    if n < 1:
        raise InvalidArgumentError(f"n must be a positive integer, got {n}")
    from haoi_envs.objects import GRASP_REGION_MARGIN

    pc = obj.sample_point_cloud(GRASP_CLOUD_POINTS, q=None, seed=seed)
    poses = obj.part_poses(None)
    regions = obj.grasp_regions
    cand_idx = movable_regions(obj)
    names = [p.name for p in obj.parts]
    pts, nrms, parts, regs = [], [], [], []
    for k in cand_idx:
        r = regions[k]
        pid = names.index(r.part)
        sel = np.flatnonzero((pc.part_id == pid) & pc.graspable)
        if sel.size == 0:
            continue
        T = np.linalg.inv(poses[pid])
        local = pc.points[sel] @ T[:3, :3].T + T[:3, 3]
        nl = pc.normals[sel] @ T[:3, :3].T
        inside = r.contains(local, GRASP_REGION_MARGIN)
        pts.append(local[inside])
        nrms.append(nl[inside])
        parts += [r.part] * int(inside.sum())
        regs += [k] * int(inside.sum())
    if not parts:
        raise InvalidArgumentError(f"{obj.name} has no graspable surface on a movable part")
    P = np.concatenate(pts)
    N = np.concatenate(nrms)
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(P), size=n, replace=len(P) < n)
    return [GraspPoint(P[i], N[i], parts[i], regs[i]) for i in pick]


@dataclass(frozen=True)
class GraspPlan:
    """A planned grasp at the start state, before the fingers close in the simulator.

    Attributes:
        strategy: one of :data:`STRATEGIES`.
        region: index into ``obj.grasp_regions``.
        point: (3,) grasp point on the surface at the start state, object frame, m.
        wrist_pos: (3,) wrist position, object frame, m.
        wrist_rot: (3, 3) hand-frame orientation, object frame.
        fingers_open: (21,) hinge angles while approaching, rad.
        fingers_closed: (21,) hinge targets of the closed grasp, rad.
        approach: (3,) unit direction the hand comes from (pre-grasp = pose + standoff * it).
        clear: (3,) unit direction to back the open hand off along if it would penetrate.
        press: (3,) offset of the wrist target while manipulating (pushes press into the face), m.
    """

    strategy: str
    region: int
    point: np.ndarray
    wrist_pos: np.ndarray
    wrist_rot: np.ndarray
    fingers_open: np.ndarray
    fingers_closed: np.ndarray
    approach: np.ndarray
    clear: np.ndarray
    press: np.ndarray


def _frame(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Right-handed rotation with x along ``x`` and z as close to ``z`` as possible."""
    x = x / np.linalg.norm(x)
    z = z - x * (z @ x)
    z = z / np.linalg.norm(z)
    return np.stack([x, np.cross(z, x), z], axis=1)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


TIP_RADIUS = 0.0075
"""Approximate fingertip capsule radius of the mean hand, m."""
SQUEEZE = 0.004
"""How far inside the surface the closed pose puts the contacting fingertip or palm, m."""
PROBE_REACH = 0.06
"""Half length of the segments probed for the part's faces (signed distance), m."""
PROBE_STEP = 0.001
THIN_PART = 0.0055
"""Regions at most this deep (half extent along the approach, m) hold a thin part whole."""
VARIANTS = 3
"""Alternatives of each strategy that the grasp fitting tries when one collides."""
PUSH_SIDESTEP = 0.07
"""Sideways shift of the third push alternative, m."""
PUSH_INSET = 0.035
"""How far inside the edge the pushing palm's centre lies, m."""
HOOK_INSET = 0.010
"""How far inside the edge the hooked fingertip reaches under the part, m."""
HOOK_MIN_START = 0.12
"""Hooks need room under the edge: opening by a hook starts at least this fraction ajar."""
PALM_SITE = np.array([0.0465, -0.006, -0.018])
"""The palm site (centre of the palmar surface) in the hand frame of the mean hand, m."""


def plan_grasp(obj, gp: GraspPoint, task: str, q: np.ndarray, rng: np.random.Generator,
               jitter_deg: float = 4.0, jitter_m: float = 0.002, variant: int = 0
               ) -> GraspPlan:  # fmt: skip
    """Plans a grasp at a sampled point for a task, at joint state ``q``.

    Args:
        obj: the articulated object.
        gp: the grasp point.
        task: ``"open"`` or ``"close"``.
        q: (J,) joint state at the start, rad or m.
        rng: random generator (orientation and position jitter, for diversity).
        jitter_deg: standard deviation of the wrist orientation jitter, degrees.
        jitter_m: standard deviation of the wrist position jitter, m.
        variant: which alternative of the strategy (:data:`VARIANTS` of them): pushes further
            inside the edge, hooks reaching deeper, wraps and pinches from the other side.
    """
    k = int(variant) % VARIANTS
    region = obj.grasp_regions[gp.region]
    strategy = strategy_for(region.label, task)
    f = region_frame(obj, region, q, thin=strategy == "pinch")
    P = obj.part_pose(gp.part, q)
    point = P[:3, :3] @ gp.point_local + P[:3, 3]
    lateral = float((point - f.centre) @ f.edge)
    line = f.centre + f.edge * lateral  # the region's centre line at the point's lateral place
    a, e, n = f.approach, f.edge, f.normal
    _, he_n, he_a = f.half_extents
    geo = _hand_geometry()
    press = np.zeros(3)
    clear = a.copy()
    pid = obj.part_index(gp.part)
    if strategy == "hook":
        # Fingers reach past the edge (hand x = a) over the face (dorsal = n) and curl back under
        # it: the closed middle fingertip lies under the part, inside the edge, squeezing up.
        R = _frame(a, n)
        tip = geo["hook_closed"][12]
        out_a = part_extent(obj, pid, q, line, a)
        edge = line + a * (out_a[1] if out_a else he_a)
        base = edge - a * HOOK_INSET * (1.0 + 0.5 * k)
        thick = part_extent(obj, pid, q, base, n)
        bottom = thick[0] if thick else -he_n
        target = base + n * (bottom - TIP_RADIUS + SQUEEZE)
        pos = target - R @ tip
        clear = _unit(a + n)
    elif strategy == "push":
        # Flat palm on the outer face, fingers pointing inward; the target presses in.
        R = _frame(-a, n)
        out_a = part_extent(obj, pid, q, line, a)
        spot = line + a * ((out_a[1] if out_a else he_a) - PUSH_INSET * (1.0 + (k == 1)))
        if k == 2:  # sideways, away from the region's middle (handles sit there)
            spot = spot + e * np.copysign(PUSH_SIDESTEP, lateral if lateral else 1.0)
        thick = part_extent(obj, pid, q, spot, n)
        palm = spot + n * ((thick[1] if thick else he_n) + 0.001)
        pos = palm - R @ PALM_SITE
        clear = n.copy()
        press = -n * SQUEEZE
    elif strategy == "wrap":
        # Palm facing the bar (dorsal = a), fingers across it, either way round.
        x = np.cross(e, a) * (1.0 if (k + int(rng.random() < 0.5)) % 2 == 0 else -1.0)
        R = _frame(x, a)
        bar = part_extent(obj, pid, q, line, a)
        if bar is not None:
            r_bar = 0.5 * (bar[1] - bar[0])
            line = line + a * 0.5 * (bar[0] + bar[1])
        else:
            r_bar = max(min(he_n, he_a) - 0.003, 0.004)
        pos = line - R @ np.array([0.088, 0.0, -(0.018 + r_bar + 0.003)])
    else:
        # Pinch: thumb-index axis across the part's thin direction, palm on the approach side;
        # on a finger ring, across the ring's wall where the point lies.
        if region.label in RING_LABELS:
            radial = point - f.centre
            radial -= a * (radial @ a)
            r = float(np.linalg.norm(radial))
            n = radial / r if r > 1e-6 else n
            line = f.centre + n * r
        n = n if k % 2 == 0 else -n
        R = _align(pinch_axis(), n, np.array([0.0, 0.0, 1.0]), a)
        # A region deeper than a thin part (the top of a stapler arm) is a face on top of a
        # thicker part: pinch its sides below the face.
        depth = he_a if he_a > THIN_PART else 0.0
        pos = line - a * depth - R @ pinch_centre()
    J = Rotation.from_rotvec(rng.normal(0.0, jitter_deg * _D, 3)).as_matrix()
    R = J @ R
    pos = point + J @ (pos - point) + rng.normal(0.0, jitter_m, 3)
    o, c = finger_poses()[strategy]
    return GraspPlan(strategy, gp.region, point, pos, R, o.copy(), c.copy(), a.copy(), clear,
                     press)  # fmt: skip


def part_extent(
    obj,
    part: int,
    q: np.ndarray,
    origin: np.ndarray,
    direction: np.ndarray,
    reach: float = PROBE_REACH,
    step: float = PROBE_STEP,
) -> tuple[float, float] | None:
    """Where a line through ``origin`` along ``direction`` runs inside one part.

    Args:
        obj: the articulated object.
        part: part index.
        q: (J,) joint state.
        origin: (3,) a point, object frame, m.
        direction: (3,) unit direction.
        reach: half length of the probed segment, m.
        step: probe spacing, m.

    Returns:
        ``(lo, hi)``: the inside interval of ``s`` (``origin + s * direction``) nearest to
        ``s = 0``, metres; ``None`` when the segment misses the part.
    """
    s = np.arange(-reach, reach + step / 2, step)
    pts = origin[None] + s[:, None] * direction[None]
    inside = obj.part_signed_distances(pts, q)[part] < 0.0
    if not inside.any():
        return None
    idx = np.flatnonzero(inside)
    k = idx[np.argmin(np.abs(s[idx]))]
    lo = hi = k
    while lo > 0 and inside[lo - 1]:
        lo -= 1
    while hi < len(s) - 1 and inside[hi + 1]:
        hi += 1
    return float(s[lo] - step / 2), float(s[hi] + step / 2)


def _align(u_hand: np.ndarray, u_world: np.ndarray, v_hand: np.ndarray, v_world: np.ndarray
           ) -> np.ndarray:  # fmt: skip
    """Rotation taking hand vector u onto world u exactly and hand v as close to world v."""

    def basis(u, v):
        u = _unit(u)
        w = v - u * (v @ u)
        if np.linalg.norm(w) < 1e-6:
            w = np.cross(u, [1.0, 0.0, 0.0])
            if np.linalg.norm(w) < 1e-6:
                w = np.cross(u, [0.0, 1.0, 0.0])
        w = _unit(w)
        return np.stack([u, w, np.cross(u, w)], axis=1)

    return basis(u_world, v_world) @ basis(u_hand, v_hand).T


def plan_summary(plan: GraspPlan) -> dict:
    """A small JSON-friendly summary of a plan (for debugging and reports)."""
    return {
        "strategy": plan.strategy,
        "region": plan.region,
        "point": np.round(plan.point, 4).tolist(),
        "wrist_pos": np.round(plan.wrist_pos, 4).tolist(),
        "wrist_rotvec": np.round(Rotation.from_matrix(plan.wrist_rot).as_rotvec(), 4).tolist(),
    }
