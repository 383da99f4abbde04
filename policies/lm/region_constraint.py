"""The grasp region an instruction names, kept when the grasp is decoded.

Parts are held at named regions (a stapler's arm at its "front end" or its "top", a cabinet or a
dishwasher door at its "handle" or at an edge; ``ArticulatedObject.grasp_regions``), and the
captions say which. Like the side (:mod:`policies.lm.side_constraint`), the region is mostly
carried by the grasp keyframe's <g>, one target id of a whole sequence, and sampled grasps miss
it: in ``benchmarks/bench_lm.py``'s region section (15 test sequences per category), grasps
drawn with the side and region free held the instruction's region in 12 (stapler) and 5
(cabinet) of 15, where the real sequences' own grasps, read the same way, held it in 9 and 15.
The decoder therefore keeps it the way it keeps the side: its grasp mask
(:func:`policies.lm.decode_rules.where_mask`) decodes every <g> entry once for the object (with
the start state's <j> and a probe hand's <l> and <r>), reads the region each would hold
(:func:`hand_regions`: the moved part's region whose centre is nearest the grasp point,
:func:`policies.lm.motion_timing.grasp_points`), and allows only the entries at a region of the
named label (and, with a named side, only those on both, where any are;
:mod:`policies.lm.decode_rules`).
"""

from __future__ import annotations

import re

import numpy as np


def part_regions(obj, part: str) -> list:
    """The grasp regions of ``part`` (``ArticulatedObject.grasp_regions``)."""
    return [g for g in obj.grasp_regions if g.part == part]


def named_region(instruction: str, obj, part: str) -> str | None:
    """The label of ``part``'s grasp regions that the instruction says (``"front end"``,
    ``"handle"``, ``"corner"``: two regions may share one, left and right), or ``None`` (no
    label said, several different ones, or a part with fewer than two labels to tell apart).

    Labels are matched as whole words, the longest first, so "top edge" is not read as "top",
    after the captions' location phrases are taken out ("near the middle" says which side, so a
    temple's "tip near the middle" names the tip, not the "middle").
    """
    from haoi_envs.data.captions import LOCATION_PHRASES
    from policies.lm.instruction import phrases_said

    regions = part_regions(obj, part)
    labels = {g.label for g in regions}
    if len(labels) < 2:
        return None
    low = instruction.lower()
    for phrases in LOCATION_PHRASES.values():
        for phrase in sorted(phrases, key=len, reverse=True):
            low = re.sub(rf"\b{re.escape(phrase)}\b", " ", low)
    said = phrases_said(low, [(label.lower(), label) for label in sorted(labels)])
    return said[0] if len(said) == 1 else None


def region_locations(obj, part: str, label: str, q: np.ndarray) -> set[str]:
    """Where across ``part`` its regions labelled ``label`` lie: the locations
    (:func:`haoi_envs.data.captions.location_of`) of their boxes' centres, corners and the
    points between (a 3 x 3 x 3 grid each), posed at ``q``.

    An instruction that names a side this set lacks ("the handle near the right end" of a door
    whose handle is on its left) names a place no hand can hold.

    Args:
        obj: the articulated object.
        part: the part's name.
        label: a region label of the part (:func:`named_region`).
        q: (J,) the object's joint values.

    Returns:
        a subset of ``{"left", "right", "centre"}`` (empty when the part has no such region).
    """
    from haoi_envs.data.captions import location_of

    pose = obj.part_pose(part, q)  # (4, 4) part frame to object frame
    bounds = obj.meshes(q)[obj.part_index(part)].bounds  # (2, 3), object frame, m
    grid = np.stack(np.meshgrid(*([(-1.0, 0.0, 1.0)] * 3), indexing="ij"), -1).reshape(-1, 3)
    out: set[str] = set()
    for g in part_regions(obj, part):
        if g.label != label:
            continue
        local = np.asarray(g.center) + (grid * np.asarray(g.half_extents)) @ g.rotation.T
        points = local @ pose[:3, :3].T + pose[:3, 3]  # (27, 3)
        out.update(location_of(p, bounds) for p in points)
    return out


def hand_regions(keypoints: np.ndarray, obj, joint: int, q: np.ndarray) -> list[str]:
    """The region label of the moved part each hand holds: the label of the region whose centre
    (posed at ``q``) is nearest the hand's grasp point.

    Args:
        keypoints: (N, 21, 3) hands' keypoints, object frame, m.
        obj: the articulated object.
        joint: the moved joint.
        q: (J,) the object's joint values.

    Returns:
        N region labels.
    """
    from policies.lm.motion_timing import grasp_points

    part = obj.joints[int(joint)].part
    regions = part_regions(obj, part)
    pose = obj.part_pose(part, q)
    centres = np.stack([np.asarray(g.center) for g in regions]) @ pose[:3, :3].T + pose[:3, 3]
    points = grasp_points(keypoints, obj, joint, q)  # (N, 3)
    dist = np.linalg.norm(points[:, None, :] - centres[None], axis=-1)  # (N, R)
    return [regions[k].label for k in dist.argmin(1)]
