"""Where the Shadow Dexterous Hand model files live: inside the installed gymnasium-robotics.

The model files are read from the installed package at run time and never copied into this
repository. The package is located without importing it (importing gymnasium_robotics registers
its environments, which is slow and unneeded: only the MJCF and STL files are used).

:func:`original_spec` parses the three files together as MuJoCo includes, the way
gymnasium-robotics' hand scenes do. The one edit made to their text is removing the ``robot0:``
name prefix: renaming a ``mujoco.MjSpec`` element leaves the references to it (contact pairs,
actuators, sensors, meshes, materials, default classes) unchanged, and a fixed tendon's joint
wraps cannot be re-pointed from Python (``MjsWrap.target`` is read-only in mujoco 4.0.1).
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path

import mujoco

from haoi_envs.errors import HaoiError

ASSET_PACKAGE = "gymnasium_robotics"
HAND_XML_SUBDIR = ("envs", "assets", "hand")
MESH_SUBDIR = ("envs", "assets", "stls", "hand")
ROBOT_XML = "robot.xml"
SHARED_XML = "shared.xml"
SHARED_ASSET_XML = "shared_asset.xml"
ORIGINAL_PREFIX = "robot0:"
"""Prefix of every name in the original files."""
INCLUDE_XML = (
    '<mujoco model="{model}"><compiler angle="radian" autolimits="true"/>'
    f'<include file="{SHARED_XML}"/><asset><include file="{SHARED_ASSET_XML}"/></asset>'
    f'<worldbody><include file="{ROBOT_XML}"/></worldbody></mujoco>'
)
"""The document that includes the three files (``{model}``: the model name)."""


class ShadowAssetsNotFoundError(HaoiError, FileNotFoundError):
    """The gymnasium-robotics Shadow Hand model files are not installed."""


@dataclass(frozen=True)
class ShadowAssetPaths:
    """Absolute paths of the Shadow Hand model files.

    Attributes:
        robot_xml: the kinematic tree (``robot.xml``).
        shared_xml: defaults, contact pairs, tendons, sensors and actuators (``shared.xml``).
        shared_asset_xml: materials and meshes (``shared_asset.xml``).
        mesh_dir: the folder holding the STL meshes.
    """

    robot_xml: Path
    shared_xml: Path
    shared_asset_xml: Path
    mesh_dir: Path


def shadow_asset_paths() -> ShadowAssetPaths:
    """Locates the Shadow Hand model files of the installed gymnasium-robotics.

    Returns:
        The absolute paths of the three MJCF files and the mesh folder.

    Raises:
        ShadowAssetsNotFoundError: if gymnasium-robotics or one of the files is missing.
    """
    spec = importlib.util.find_spec(ASSET_PACKAGE)
    if spec is None or not spec.submodule_search_locations:
        raise ShadowAssetsNotFoundError(
            f"package {ASSET_PACKAGE!r} is not installed; the ShadowHand model files come from "
            "it (pip install gymnasium-robotics)"
        )
    root = Path(next(iter(spec.submodule_search_locations)))
    hand_dir = root.joinpath(*HAND_XML_SUBDIR)
    paths = ShadowAssetPaths(
        robot_xml=hand_dir / ROBOT_XML,
        shared_xml=hand_dir / SHARED_XML,
        shared_asset_xml=hand_dir / SHARED_ASSET_XML,
        mesh_dir=root.joinpath(*MESH_SUBDIR),
    )
    missing = [
        str(p)
        for p in (paths.robot_xml, paths.shared_xml, paths.shared_asset_xml, paths.mesh_dir)
        if not p.exists()
    ]
    if missing:
        raise ShadowAssetsNotFoundError(
            f"ShadowHand model files missing from {ASSET_PACKAGE}: {', '.join(missing)}"
        )
    return paths


def original_spec(model_name: str) -> mujoco.MjSpec:
    """The three Shadow Hand files parsed together, without the ``robot0:`` prefix.

    Args:
        model_name: the spec's model name.

    Returns:
        A new uncompiled spec (the forearm mount, textures and ``<size>`` settings included); mesh
        files are absolute paths.

    Raises:
        ShadowAssetsNotFoundError: if gymnasium-robotics or one of the files is missing.
    """
    paths = shadow_asset_paths()
    files = (paths.robot_xml, paths.shared_xml, paths.shared_asset_xml)
    include = {p.name: p.read_text().replace(ORIGINAL_PREFIX, "").encode() for p in files}
    spec = mujoco.MjSpec.from_string(INCLUDE_XML.format(model=model_name), include=include)
    for mesh in spec.meshes:
        mesh.file = str(paths.mesh_dir / mesh.file)
    return spec
