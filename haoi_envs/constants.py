"""Names and conventions shared by the whole project, in one place.

Hand frame (the MANO-like hand, right hand): origin at the wrist joint; +x points from the wrist
toward the middle-finger knuckle (MCP); +z is the dorsal normal (out of the back of the hand); +y
completes a right-handed frame and points toward the thumb. A hand lying palm down with fingers
forward therefore has its hand frame aligned with a world frame of x forward, y left, z up.
Finger flexion is a positive rotation about the joint's +y axis; abduction is about +z.

Keypoints use the MANO-21 order (the MediaPipe/OpenPose order): 0 wrist; 1-4 thumb (CMC, MCP, IP,
tip); 5-8 index (MCP, PIP, DIP, tip); 9-12 middle; 13-16 ring; 17-20 little.

MANO's internal 16-joint order is 0 wrist; 1-3 index; 4-6 middle; 7-9 little; 10-12 ring;
13-15 thumb. Pose parameters (15 x 3 axis-angle) follow MANO's order for joints 1..15.
"""

from __future__ import annotations

CATEGORIES: tuple[str, ...] = (
    "laptop",
    "box",
    "stapler",
    "scissors",
    "cabinet",
    "dishwasher",
    "eyeglasses",
)
"""The seven articulated object categories of HAOI-Lang."""

JOINT_TYPES: tuple[str, ...] = ("revolute", "prismatic")

TASKS: tuple[str, ...] = ("open", "close")

FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "ring", "little")

MANO_JOINT_NAMES: tuple[str, ...] = (
    "wrist",
    "index1",
    "index2",
    "index3",
    "middle1",
    "middle2",
    "middle3",
    "little1",
    "little2",
    "little3",
    "ring1",
    "ring2",
    "ring3",
    "thumb1",
    "thumb2",
    "thumb3",
)
"""MANO's internal 16-joint order. ``*1`` is the finger's base joint (MCP; thumb CMC)."""

MANO_PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14)
"""Parent of each MANO joint (index into :data:`MANO_JOINT_NAMES`; -1 for the root)."""

KEYPOINT_NAMES: tuple[str, ...] = (
    "wrist",
    "thumb_cmc",
    "thumb_mcp",
    "thumb_ip",
    "thumb_tip",
    "index_mcp",
    "index_pip",
    "index_dip",
    "index_tip",
    "middle_mcp",
    "middle_pip",
    "middle_dip",
    "middle_tip",
    "ring_mcp",
    "ring_pip",
    "ring_dip",
    "ring_tip",
    "little_mcp",
    "little_pip",
    "little_dip",
    "little_tip",
)
"""The 21 keypoints in MANO-21 order."""

NUM_KEYPOINTS = 21
NUM_MANO_JOINTS = 16
NUM_HAND_VERTICES = 778

MANO16_TO_21: tuple[int, ...] = (
    0,
    13,
    14,
    15,
    16,
    1,
    2,
    3,
    17,
    4,
    5,
    6,
    18,
    10,
    11,
    12,
    19,
    7,
    8,
    9,
    20,
)
"""Index into the 21 points ``[16 MANO joints, 5 tips (thumb, index, middle, ring, little)]`` for
each MANO-21 keypoint: ``keypoints21 = concat(joints16, tips5)[MANO16_TO_21]``."""

FINGERTIP_KEYPOINTS: tuple[int, ...] = (4, 8, 12, 16, 20)
"""MANO-21 indices of the five fingertips, thumb to little."""

KEYPOINT_GROUPS: dict[str, tuple[int, ...]] = {
    "wrist": (0,),
    "knuckles": (1, 5, 9, 13, 17),
    "middle_joints": (2, 6, 10, 14, 18),
    "distal_joints": (3, 7, 11, 15, 19),
    "tips": FINGERTIP_KEYPOINTS,
}
"""MANO-21 keypoints grouped by level, for per-group error reports."""

FINGER_KEYPOINTS: dict[str, tuple[int, ...]] = {
    "thumb": (1, 2, 3, 4),
    "index": (5, 6, 7, 8),
    "middle": (9, 10, 11, 12),
    "ring": (13, 14, 15, 16),
    "little": (17, 18, 19, 20),
}
