"""The open MANO-like hand: torch model, anatomical hinges, mesh and MuJoCo twin.

Conventions are those of :mod:`haoi_envs.constants` (right hand; hand frame x wrist->middle MCP,
z dorsal, y toward the thumb; MANO joint order; MANO-21 keypoints). See
:mod:`haoi_envs.hand.model` for the parameterisation, :mod:`haoi_envs.hand.anatomy` for the
proportions and the 10 shape parameters, :mod:`haoi_envs.hand.hinges` for the 21 hinges and
:mod:`haoi_envs.hand.mjcf` for the MuJoCo body and :mod:`haoi_envs.hand.skin` for its
778-vertex skin.
"""

from haoi_envs.hand.anatomy import SHAPE_NAMES, SHAPE_UNIT
from haoi_envs.hand.bones import BONES, KEYPOINT_PARENTS, bone_lengths
from haoi_envs.hand.containment import hand_contains, part_winding_numbers
from haoi_envs.hand.hinges import (
    HINGE_LIMITS,
    HINGE_NAMES,
    clip_hinges,
    hinges_to_pose,
    pose_to_hinges,
)
from haoi_envs.hand.mesh_template import FACES, PART_FACES, PART_NAMES, PART_OF_VERTEX
from haoi_envs.hand.mjcf import (
    HandMjcf,
    build_hand_element,
    build_hand_fragment,
    params_to_qpos,
    qpos_to_params,
)
from haoi_envs.hand.model import HandOutput, ManoLikeHand
from haoi_envs.hand.numpy_api import forward_numpy, rest_keypoints

__all__ = [
    "BONES",
    "FACES",
    "HINGE_LIMITS",
    "HINGE_NAMES",
    "KEYPOINT_PARENTS",
    "PART_FACES",
    "PART_NAMES",
    "PART_OF_VERTEX",
    "SHAPE_NAMES",
    "SHAPE_UNIT",
    "HandMjcf",
    "HandOutput",
    "ManoLikeHand",
    "bone_lengths",
    "build_hand_element",
    "build_hand_fragment",
    "clip_hinges",
    "forward_numpy",
    "hand_contains",
    "hinges_to_pose",
    "params_to_qpos",
    "part_winding_numbers",
    "pose_to_hinges",
    "qpos_to_params",
    "rest_keypoints",
]
