"""Correspondence between the ShadowHand and the 21 MANO-like keypoints (MANO-21 order).

Each of the 21 keypoints of :data:`haoi_envs.constants.KEYPOINT_NAMES` has a site on the
ShadowHand, named ``<prefix>kp_<keypoint name>`` (e.g. ``shadow/kp_index_tip``). Joint keypoints
sit at the joint centres, i.e. at the origin of the body that carries the joint (the Shadow's
joint axes pass through their body origins); tips sit on the finger axis at the end of the
distal link, 1-2 mm inside the end of the fingertip mesh (the MANO tip vertex is at the very end
of the finger).

ShadowHand body frames (gymnasium-robotics ``robot.xml``): +z runs along the fingers (wrist to
fingertips), +x points toward the thumb/index side, +y is dorsal (finger flexion bends toward -y).
The table, keypoint by keypoint (Shadow joint names in brackets, body-local offsets in metres):

==============  ===================  ==========================================================
Keypoint        Shadow body          Where
==============  ===================  ==========================================================
wrist           palm                 origin: the WRJ0 (flexion) axis, 34 mm above WRJ1
thumb_cmc       thbase               origin: base of the thumb [THJ4, THJ3]
thumb_mcp       thhub                origin: 38 mm along the thumb [THJ2, THJ1]
thumb_ip        thdistal             origin [THJ0]
thumb_tip       thdistal             (0, 0, 0.033): thumb tip (mesh ends at 0.035)
index_mcp       ffknuckle            origin: knuckle [FFJ3 abduction, FFJ2 flexion]
index_pip       ffmiddle             origin [FFJ1]
index_dip       ffdistal             origin [FFJ0, tendon-coupled to FFJ1]
index_tip       ffdistal             (0, 0, 0.029): fingertip (mesh ends at 0.0305)
middle_*        mf* bodies           as index [MFJ3..MFJ0]
ring_*          rf* bodies           as index [RFJ3..RFJ0]
little_mcp      lfknuckle            origin [LFJ3, LFJ2]; the metacarpal LFJ4 cups the palm
little_pip/...  lf* bodies           as index [LFJ1, LFJ0]
==============  ===================  ==========================================================
"""

from __future__ import annotations

KEYPOINT_SITE_PREFIX = "kp_"
"""Keypoint sites are named ``<model prefix>kp_<keypoint name>``."""

FINGER_TIP_OFFSET = 0.029
"""Distal-link distance (m) of the index/middle/ring/little tip keypoint."""

THUMB_TIP_OFFSET = 0.033
"""Distal-link distance (m) of the thumb tip keypoint."""

KEYPOINT_BODIES: tuple[tuple[str, str, tuple[float, float, float]], ...] = (
    ("wrist", "palm", (0.0, 0.0, 0.0)),
    ("thumb_cmc", "thbase", (0.0, 0.0, 0.0)),
    ("thumb_mcp", "thhub", (0.0, 0.0, 0.0)),
    ("thumb_ip", "thdistal", (0.0, 0.0, 0.0)),
    ("thumb_tip", "thdistal", (0.0, 0.0, THUMB_TIP_OFFSET)),
    ("index_mcp", "ffknuckle", (0.0, 0.0, 0.0)),
    ("index_pip", "ffmiddle", (0.0, 0.0, 0.0)),
    ("index_dip", "ffdistal", (0.0, 0.0, 0.0)),
    ("index_tip", "ffdistal", (0.0, 0.0, FINGER_TIP_OFFSET)),
    ("middle_mcp", "mfknuckle", (0.0, 0.0, 0.0)),
    ("middle_pip", "mfmiddle", (0.0, 0.0, 0.0)),
    ("middle_dip", "mfdistal", (0.0, 0.0, 0.0)),
    ("middle_tip", "mfdistal", (0.0, 0.0, FINGER_TIP_OFFSET)),
    ("ring_mcp", "rfknuckle", (0.0, 0.0, 0.0)),
    ("ring_pip", "rfmiddle", (0.0, 0.0, 0.0)),
    ("ring_dip", "rfdistal", (0.0, 0.0, 0.0)),
    ("ring_tip", "rfdistal", (0.0, 0.0, FINGER_TIP_OFFSET)),
    ("little_mcp", "lfknuckle", (0.0, 0.0, 0.0)),
    ("little_pip", "lfmiddle", (0.0, 0.0, 0.0)),
    ("little_dip", "lfdistal", (0.0, 0.0, 0.0)),
    ("little_tip", "lfdistal", (0.0, 0.0, FINGER_TIP_OFFSET)),
)
"""``(keypoint name, Shadow body (unprefixed), site position in the body frame (m))`` for the 21
keypoints, in MANO-21 order."""

KEYPOINT_SITES: tuple[str, ...] = tuple(KEYPOINT_SITE_PREFIX + k for k, _, _ in KEYPOINT_BODIES)
"""Unprefixed keypoint site names, MANO-21 order."""


def keypoint_site_names(prefix: str) -> tuple[str, ...]:
    """The 21 keypoint site names with the model prefix, in MANO-21 order."""
    return tuple(prefix + s for s in KEYPOINT_SITES)
