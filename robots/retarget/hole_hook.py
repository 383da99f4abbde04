"""A fingertip hooked inside a hole of the moved part (``RetargetConfig(hole_hook=True)``).

Some human grasps move a small part by friction alone: on a scissors ring lying flat, the
human's thumb and index can both sit on the side the ring moves toward, pressing on the 5-8 mm
tube, and drag it. The ShadowHand's fingertips (7-9 mm round) do not give that friction. But a
scissors ring is a hole wider than a Shadow fingertip (22-32 mm), and a fingertip inside it
pushes the ring's wall whichever way the ring moves. :func:`hooked_plan` replaces the index
fingertip's contact target with that point: inside the hole of the grasp region nearest the
human's fingertips, against the wall on the side the part moves toward, for every frame (the
target rides with the part). A part without such a hole near the grasp keeps its plan.

The robot then does something to the part that the human did not do with the same finger, so
the demos builder tries it only where the other settings lost the sequence
(``robots.demos.refinement``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from robots.retarget.object_terms import SEGMENTS, ContactPlan, ObjectTerms

HOOK_SEGMENT = next(i for i, s in enumerate(SEGMENTS) if s[0] == "index_distal")
"""The contact segment that hooks: the index's distal phalanx."""
HOLE_MARGIN = 0.001
"""A hole hooks when its centre lies at least the fingertip's radius plus this from the part, m;
the fingertip's surface is put this far from the wall: inside the collision limit's clearance
(``RetargetConfig.collision_min_distance``) on purpose, so the limit holds the finger against
the wall and the press pushes on it."""
FLOOR_CLEARANCE = 0.003
"""The hooking fingertip's axis stays at least its radius plus this above the floor (z = 0 of
the object frame, where the objects stand), m: 1 mm more than the collision limit's clearance
(``RetargetConfig.collision_min_distance``), so the limit and the target do not fight (at 2 mm
a hook on a train-split scissors ring did not hold)."""
REACH = 0.03
"""A hole hooks when its centre is within this of a human fingertip (thumb, index or middle) at
the first valid frame, m."""


def hooked_plan(
    terms: ObjectTerms,
    plan: ContactPlan,
    keypoints: np.ndarray,
    source_q: np.ndarray,
    source_poses: np.ndarray,
    part: int,
    ik_poses: np.ndarray | None = None,
) -> ContactPlan:
    """The contact plan with the index fingertip hooked inside a hole of the moved part.

    Args:
        terms: the object mode's object data.
        plan: the plan of :meth:`ObjectTerms.contact_plan`.
        keypoints: (T, 21, 3) human keypoints, object frame, m.
        source_q: (T, J) the source's joint values, rad or m.
        source_poses: (T, 4, 4) the moved part's poses at ``source_q``.
        part: the moved part's index.
        ik_poses: (T, 4, 4) the part's poses the IK poses it at (carried to the replay's
            start), also kept clear of the floor; None: ``source_poses``.

    Returns:
        The plan, hooked where a grasp region of the part is centred on a hole wider than the
        fingertip within :data:`REACH` of a human fingertip at the first valid frame and the
        source moves its joint (the hooked point kept above the floor at every pose and
        clear of the part); else ``plan`` itself.
    """
    obj = terms.obj
    q = np.asarray(source_q, dtype=np.float64)
    joint = int(np.argmax(np.abs(q[-1] - q[0])))
    direction = float(np.sign(q[-1, joint] - q[0, joint]))
    radius = float(terms.robot_radius[HOOK_SEGMENT])
    name = obj.parts[part].name
    regions = [r for r in obj.grasp_regions if r.part == name]
    valid = np.isfinite(keypoints).all(axis=(1, 2))
    if direction == 0 or not regions or not valid.any():
        return plan
    first = int(np.argmax(valid))
    centres = np.array([r.center for r in regions], dtype=np.float64)  # (R, 3), part frame
    clearance = terms._sdf_local(part, centres)  # (R,) hole radius where positive, m
    inv = np.linalg.inv(source_poses[first])
    tips = keypoints[first, [4, 8, 12]] @ inv[:3, :3].T + inv[:3, 3]  # thumb, index, middle
    near = np.linalg.norm(centres[:, None] - tips[None], axis=-1).min(axis=1)  # (R,)
    ok = (clearance > radius + HOLE_MARGIN) & (near < REACH)
    if not ok.any():
        return plan
    k = int(np.flatnonzero(ok)[np.argmin(near[ok])])
    centre, approach = centres[k], np.asarray(regions[k].approach, dtype=np.float64)
    # Where the hole's centre goes as the joint moves the source's way, in the part's frame
    # (constant for a rigid part turning about, or sliding along, a fixed axis).
    step = 1e-4
    q0 = np.clip(q[0], terms._obj_lo + step, terms._obj_hi - step)  # the source may start
    q1 = q0.copy()  # past a limit, where the pose no longer moves
    q1[joint] += step * direction
    p0, p1 = terms.part_poses(part, np.stack([q0, q1]))
    world = p0[:3, :3] @ centre + p0[:3, 3]
    moved = p1[:3, :3] @ centre + p1[:3, 3]
    push = p0[:3, :3].T @ (moved - world)
    push -= approach * float(push @ approach)  # in the hole's plane
    if np.linalg.norm(push) < 1e-12:
        return plan
    push /= np.linalg.norm(push)
    target = centre + push * (float(clearance[k]) - radius - HOLE_MARGIN)
    # Above the floor at every pose: raised along the world's z at the lowest one.
    poses = source_poses if ik_poses is None else np.concatenate([source_poses, ik_poses])
    heights = poses[:, 2, :3] @ target + poses[:, 2, 3]  # (2T,), m
    low = int(np.argmin(heights))
    lift = radius + FLOOR_CLEARANCE - float(heights[low])
    if lift > 0:
        target = target + poses[low, :3, :3].T @ np.array([0.0, 0.0, lift])
    if float(terms._sdf_local(part, target[None])[0]) <= radius:  # raised out of the hole
        return plan
    target_local = plan.target_local.copy()
    normal_local = plan.normal_local.copy()
    active = plan.active.copy()
    target_local[:, HOOK_SEGMENT] = target
    normal_local[:, HOOK_SEGMENT] = -push  # the wall's outward normal: the press pushes on it
    active[:, HOOK_SEGMENT] = valid
    return dataclasses.replace(
        plan, active=active, target_local=target_local, normal_local=normal_local
    )
