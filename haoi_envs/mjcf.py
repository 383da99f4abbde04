"""MJCF text: fragments, standalone documents and the scene as one document.

Scenes are composed as ``mujoco.MjSpec`` s in :mod:`haoi_envs.scene`: each element (the
articulated object, a hand) is a spec with its own names, attached under a name prefix. This
module holds the MJCF *text* forms: an :class:`MjcfFragment` (already-prefixed pieces of MJCF,
what elements export), :func:`fragment_mjcf` (one fragment as a standalone MJCF document, which
``MjSpec.from_string`` reads) and :func:`compose_scene` (a scene of fragments as one MJCF
document, for export), with the shared physics options (``../shared/notes/contact-physics.md``:
2 ms, implicitfast, elliptic cone, impratio 10).

Collision filtering (``contype``/``conaffinity``): hands use (1, 0), objects and the floor (0, 1).
A pair collides when ``contype_a & conaffinity_b or contype_b & conaffinity_a``, so the hand
touches the object and the floor, never itself, and object parts never collide with each other
(their articulation is fully defined by their joints).
"""

from __future__ import annotations

import html
import os
import re
from dataclasses import dataclass, field

HAND_CONTYPE, HAND_CONAFFINITY = 1, 0
OBJECT_PREFIX = "obj/"
"""Name prefix of an articulated object's bodies, joints and sites in every composed scene
(environments, rendering, retargeting)."""
OBJECT_CONTYPE, OBJECT_CONAFFINITY = 0, 1
COLLISION_GEOM_GROUP = 3
"""Visual group of collision geoms that a visual mesh (a skin) stands in for: not rendered by
default (MuJoCo renders geom groups 0-2), so renders show the mesh."""

TIMESTEP = 0.002
"""Physics timestep, seconds."""

CONTACT_DEFAULTS = (
    'condim="4" friction="1.0 0.01 0.0002" solref="0.004 1" solimp="0.95 0.99 0.001 0.5 2"'
)
"""Hand-object contact parameters measured to give at most 1 mm penetration."""

SKY_TOP = ".98 .99 1"
SKY_HORIZON = ".80 .86 .93"
"""RGB of the sky gradient behind every scene (zenith, horizon): a light background in renders."""


@dataclass(frozen=True)
class MjcfFragment:
    """Pieces of MJCF XML that one model element contributes to a scene.

    Each attribute holds the *children* of the MJCF section of the same name, as XML text
    (for example ``worldbody`` is one or more ``<body>`` elements). Names inside must be
    prefixed by the producer so fragments never clash.
    """

    worldbody: str = ""
    asset: str = ""
    default: str = ""
    actuator: str = ""
    contact: str = ""
    equality: str = ""
    tendon: str = ""
    sensor: str = ""
    compiler_meshdir: str | None = None
    """Directory of the fragment's relative mesh (and skin, height field) files."""
    deformable: str = ""
    """Children of ``<deformable>``: skins (visual meshes deformed by bodies) and flexes."""


@dataclass(frozen=True)
class SceneOptions:
    """Physics and visual options of a composed scene."""

    timestep: float = TIMESTEP
    integrator: str = "implicitfast"
    cone: str = "elliptic"
    impratio: float = 10.0
    iterations: int = 50
    ls_iterations: int = 20
    floor: bool = True
    offwidth: int = 640
    offheight: int = 480
    extra_option: str = field(default="")


_SECTIONS = (
    "default",
    "asset",
    "deformable",
    "contact",
    "equality",
    "tendon",
    "actuator",
    "sensor",
)
_COMPILER = 'angle="radian" autolimits="true"'
_FILE_ATTR = re.compile(r'(<(?:mesh|skin|hfield)\b[^>]*?\bfile=")([^"]*)(")')


def fragment_mjcf(fragment: MjcfFragment, model_name: str = "fragment") -> str:
    """One fragment as a standalone MJCF document (no floor, light or physics options).

    Args:
        fragment: the fragment.
        model_name: the ``<mujoco model=...>`` name.

    Returns:
        The MJCF XML text; its ``<compiler>`` keeps the fragment's ``meshdir``.
    """
    meshdir = f' meshdir="{fragment.compiler_meshdir}"' if fragment.compiler_meshdir else ""
    body = "\n".join(
        f"<{k}>\n{getattr(fragment, k)}\n</{k}>" for k in _SECTIONS if getattr(fragment, k)
    )
    return f"""<mujoco model="{html.escape(model_name, quote=True)}">
<compiler {_COMPILER}{meshdir}/>
{body}
<worldbody>
{fragment.worldbody}
</worldbody>
</mujoco>
"""


def _with_mesh_paths(fragment: MjcfFragment, section: str) -> str:
    """A section's text with relative mesh/skin/height-field files joined to the fragment's
    ``compiler_meshdir`` (absolute paths and fragments without a meshdir are unchanged)."""
    text: str = getattr(fragment, section)
    meshdir = fragment.compiler_meshdir
    if not meshdir or not text:
        return text

    def join(m: re.Match[str]) -> str:
        path = m.group(2)
        return (
            m.group(0)
            if os.path.isabs(path)
            else m.group(1) + os.path.join(meshdir, path) + m.group(3)
        )

    return _FILE_ATTR.sub(join, text)


def compose_scene(
    fragments: list[MjcfFragment],
    options: SceneOptions | None = None,
    model_name: str = "haoi_scene",
) -> str:
    """Joins fragments into one MJCF document (the scene's text form, for export).

    Models are composed from specs by :func:`haoi_envs.scene.compose_spec`; this text holds the
    same scene for fragments whose names already carry their prefixes. Each fragment keeps its
    own mesh directory: its relative mesh files are written joined to its ``compiler_meshdir``.

    Args:
        fragments: model elements (object, hand, ...), each with prefixed names.
        options: physics options; defaults follow the measured contact settings.
        model_name: the ``<mujoco model=...>`` name.

    Returns:
        The MJCF XML text, ready for ``mujoco.MjModel.from_xml_string``.
    """
    o = options or SceneOptions()

    def join(attr: str) -> str:
        texts = (_with_mesh_paths(f, attr) for f in fragments)
        return "\n".join(t for t in texts if t)

    floor = ""
    if o.floor:
        floor = (
            '<geom name="floor" type="plane" size="3 3 0.05" material="floor_mat" '
            f'contype="{OBJECT_CONTYPE}" conaffinity="{OBJECT_CONAFFINITY}"/>'
        )
    sections = {
        "default": join("default"),
        "asset": (
            # a light sky behind the scene (the renders' background; black without it)
            f'<texture name="sky" type="skybox" builtin="gradient" rgb1="{SKY_TOP}" '
            f'rgb2="{SKY_HORIZON}" width="32" height="256"/>'
            '<texture name="grid" type="2d" builtin="checker" rgb1=".82 .82 .80" '
            'rgb2=".74 .74 .72" '
            'width="256" height="256"/>'
            '<material name="floor_mat" texture="grid" texrepeat="8 8" reflectance="0"/>'
            + join("asset")
        ),
        **{k: join(k) for k in _SECTIONS if k not in ("default", "asset")},
    }
    body = "\n".join(f"<{k}>\n{v}\n</{k}>" for k, v in sections.items() if v)
    return f"""<mujoco model="{model_name}">
<compiler {_COMPILER}/>
<option timestep="{o.timestep}" integrator="{o.integrator}" cone="{o.cone}" impratio="{o.impratio}"
        iterations="{o.iterations}" ls_iterations="{o.ls_iterations}" {o.extra_option}/>
<visual><global offwidth="{o.offwidth}" offheight="{o.offheight}"/>
<quality shadowsize="0"/><headlight ambient=".45 .45 .45" diffuse=".6 .6 .6"/></visual>
{body}
<worldbody>
<light name="key" pos="0.6 -0.6 2.0" dir="-0.3 0.3 -1" castshadow="false"/>
{floor}
{join("worldbody")}
</worldbody>
</mujoco>
"""
