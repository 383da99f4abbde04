"""Articulated objects: seven procedural categories, URDF/MJCF import, one interface.

See :mod:`haoi_envs.objects.articulated_object` for the canonical object frame, the joint
convention (q = 0 closed, range ``(0, q_max)``) and the signed-distance sign (negative inside).
"""

from __future__ import annotations

from haoi_envs.objects.articulated_object import ArticulatedObject
from haoi_envs.objects.file_import import load_object
from haoi_envs.objects.grasp_region import GRASP_REGION_MARGIN, GraspRegion
from haoi_envs.objects.joint_spec import JointSpec
from haoi_envs.objects.mass_properties import PartMassProperties
from haoi_envs.objects.mjcf_import import load_mjcf
from haoi_envs.objects.part import Part
from haoi_envs.objects.point_cloud import PointCloud
from haoi_envs.objects.primitive import PRIMITIVE_KINDS, Primitive
from haoi_envs.objects.registry import (
    INSTANCES_PER_CATEGORY,
    instance_seed,
    list_categories,
    make_object,
    variants,
)
from haoi_envs.objects.urdf_import import load_urdf

__all__ = [
    "GRASP_REGION_MARGIN",
    "INSTANCES_PER_CATEGORY",
    "PRIMITIVE_KINDS",
    "ArticulatedObject",
    "GraspRegion",
    "JointSpec",
    "Part",
    "PartMassProperties",
    "PointCloud",
    "Primitive",
    "instance_seed",
    "list_categories",
    "load_mjcf",
    "load_object",
    "load_urdf",
    "make_object",
    "variants",
]
