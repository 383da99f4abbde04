"""One entry point for imported objects: a URDF or MJCF file, told apart by its root element."""

from __future__ import annotations

import os
from collections.abc import Mapping

from haoi_envs.errors import InvalidChoiceError
from haoi_envs.objects.articulated_object import ArticulatedObject
from haoi_envs.objects.import_common import read_xml

FORMATS = {"robot": "URDF", "mujoco": "MJCF"}
"""Root element of each supported file format."""


def load_object(
    path: str | os.PathLike,
    graspable: list[str] | Mapping[str, str] | None = None,
    category: str = "custom",
    joint_range_override: Mapping[str, tuple[float, float]] | None = None,
    *,
    recentre: bool = True,
    name: str | None = None,
) -> ArticulatedObject:
    """Loads an articulated object from a URDF (``<robot>``) or MJCF (``<mujoco>``) file.

    Args:
        path: the file (any extension; the root element decides the format).
        graspable: link (URDF) or body (MJCF) names whose oriented bounding boxes become grasp
            regions, or ``{name: label}``; ``None``: one region per moving part.
        category: the object's category.
        joint_range_override: ``{joint: (closed, open)}`` in file joint values (rad or m).
        recentre: shift so the closed footprint is centred and the bottom is at z = 0.
        name: object name (default: the file's robot or model name).

    Returns:
        The object (``instance`` None; ``meta["source"]`` and ``meta["format"]`` name the file).

    Raises:
        InvalidArgumentError: a missing or non-XML file, or one the importer refuses.
        InvalidChoiceError: a root element other than ``<robot>`` or ``<mujoco>``.
    """
    from haoi_envs.objects.mjcf_import import load_mjcf
    from haoi_envs.objects.urdf_import import load_urdf

    path = os.path.abspath(os.fspath(path))
    tag = read_xml(path, "URDF or MJCF").tag
    if tag not in FORMATS:
        raise InvalidChoiceError(
            f"root element of {path} (URDF <robot> or MJCF <mujoco>)", tag, list(FORMATS)
        )
    load = load_urdf if tag == "robot" else load_mjcf
    return load(path, graspable, category, joint_range_override, recentre=recentre, name=name)
