"""Scene composition: element specs attached under name prefixes.

A scene is a ``mujoco.MjSpec`` holding the shared physics options, the light, the floor and its
materials (:func:`scene_spec`), to which each element (an articulated object, a hand) is attached
as its own spec under a name prefix, the way dm_control's composer attaches entities:
``MjSpec.attach`` prefixes every name of the element (bodies, joints, geoms, sites, actuators,
tendons, assets, default classes and the references between them) and keeps the element's own
compiler settings, so each element's mesh directory and defaults stay its own.

An element is a :class:`SceneElement`: a spec whose names carry no prefix, and the prefix it is
attached with (``ArticulatedObject.to_element()``, ``haoi_envs.hand.build_hand_element``,
``robots.shadow.model.shadow_element``). Names are checked before attaching: an element whose
prefixed names would repeat a name already in the scene is refused with
:class:`~haoi_envs.errors.InvalidArgumentError`.

Fragments whose names already carry their prefixes (:class:`~haoi_envs.mjcf.MjcfFragment`, the
MJCF text the elements also export) can still be given: they are part of the scene's base
document, before every attached element.

Example::

    scene = compose_spec([obj.to_element(), hand_element])
    model = compile_spec(scene)
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import mujoco

from haoi_envs.errors import InvalidArgumentError
from haoi_envs.mjcf import MjcfFragment, SceneOptions, compose_scene, fragment_mjcf

NAMED_LISTS: tuple[str, ...] = (
    "bodies",
    "joints",
    "geoms",
    "sites",
    "cameras",
    "lights",
    "meshes",
    "skins",
    "hfields",
    "textures",
    "materials",
    "flexes",
    "pairs",
    "excludes",
    "equalities",
    "tendons",
    "actuators",
    "sensors",
    "numerics",
    "texts",
    "tuples",
    "keys",
)
"""The ``MjSpec`` element lists whose names must be unique in a compiled model (per list)."""


@dataclass(frozen=True)
class SceneElement:
    """One element of a scene: a spec and the prefix it is attached with.

    Attributes:
        spec: the element's spec; its names carry no prefix. Attaching copies it, so one element
            can go into several scenes.
        prefix: prepended to every name of the element in the scene (non-empty, no spaces).
    """

    spec: mujoco.MjSpec
    prefix: str

    def __post_init__(self) -> None:
        check_prefix(self.prefix)


def check_prefix(prefix: str) -> None:
    """Raises :class:`InvalidArgumentError` unless ``prefix`` is a non-empty name prefix.

    Args:
        prefix: the prefix.
    """
    if not isinstance(prefix, str) or not prefix or any(c.isspace() for c in prefix):
        raise InvalidArgumentError(
            f"invalid name prefix {prefix!r}: give a non-empty string without spaces, e.g. 'obj/'"
        )


def fragment_spec(fragment: MjcfFragment, model_name: str = "fragment") -> mujoco.MjSpec:
    """The spec of one fragment on its own (its names as written, its own ``meshdir``).

    Args:
        fragment: the fragment.
        model_name: the spec's model name.

    Returns:
        The uncompiled spec.
    """
    return mujoco.MjSpec.from_string(fragment_mjcf(fragment, model_name))


def scene_spec(
    options: SceneOptions | None = None,
    model_name: str = "haoi_scene",
    fragments: Sequence[MjcfFragment] = (),
) -> mujoco.MjSpec:
    """The base of a scene: physics options, light, floor (``options.floor``), sky and floor
    materials, and any already-prefixed fragments.

    Args:
        options: physics options; the project's defaults.
        model_name: the model name.
        fragments: fragments with prefixed names, part of the base.

    Returns:
        The uncompiled spec, ready for :func:`attach`.
    """
    spec = mujoco.MjSpec.from_string(compose_scene(list(fragments), options, model_name))
    spec.copy_during_attach = True  # attached elements stay reusable
    return spec


def spec_names(spec: mujoco.MjSpec, prefix: str = "") -> dict[str, set[str]]:
    """Every element name of a spec per element list (the world body left out).

    Args:
        spec: the spec.
        prefix: prepended to each name (the names the spec would have attached with it).

    Returns:
        ``{list name: names}`` for :data:`NAMED_LISTS`.
    """
    out: dict[str, set[str]] = {}
    for kind in NAMED_LISTS:
        items: Iterable = getattr(spec, kind)
        skip = "world" if kind == "bodies" else ""
        out[kind] = {prefix + e.name for e in items if e.name and e.name != skip}
    return out


def attach(scene: mujoco.MjSpec, element: SceneElement, body: mujoco.MjsBody | None = None) -> None:
    """Attaches an element to a scene under its prefix.

    Args:
        scene: the scene (e.g. from :func:`scene_spec`); edited in place.
        element: the element; its spec is copied, not consumed.
        body: the scene body the element hangs from (default: the world body), at that body's
            frame.

    Raises:
        InvalidArgumentError: a prefixed name of the element is already in the scene.
    """
    have = spec_names(scene)
    new = spec_names(element.spec, element.prefix)
    clashes = {k: sorted(have[k] & new[k]) for k in NAMED_LISTS if have[k] & new[k]}
    if clashes:
        listed = "; ".join(f"{k}: {', '.join(v[:5])}" for k, v in clashes.items())
        raise InvalidArgumentError(
            f"cannot attach {element.spec.modelname!r} under prefix {element.prefix!r}: its names "
            f"are already in the scene ({listed}); give the element a prefix of its own"
        )
    parent = scene.worldbody if body is None else body
    scene.attach(element.spec, prefix=element.prefix, frame=parent.add_frame())


def compose_spec(
    elements: Sequence[SceneElement | MjcfFragment],
    options: SceneOptions | None = None,
    model_name: str = "haoi_scene",
) -> mujoco.MjSpec:
    """Composes a scene: the base (:func:`scene_spec`) with each element attached.

    Args:
        elements: scene elements in body order; already-prefixed fragments, if any, come first
            (they are part of the base).
        options: physics options; the project's defaults (floor included).
        model_name: the model name.

    Returns:
        The uncompiled scene spec.

    Raises:
        InvalidArgumentError: a fragment after an element, or a name clash.
    """
    fragments = [e for e in elements if isinstance(e, MjcfFragment)]
    attached = [e for e in elements if isinstance(e, SceneElement)]
    if list(elements) != [*fragments, *attached]:
        raise InvalidArgumentError(
            "compose_spec: give already-prefixed MjcfFragments before the SceneElements "
            "(fragments are part of the scene's base)"
        )
    scene = scene_spec(options, model_name, fragments)
    for e in attached:
        attach(scene, e)
    return scene


def compile_spec(spec: mujoco.MjSpec, what: str = "the scene") -> mujoco.MjModel:
    """Compiles a scene spec.

    Args:
        spec: the spec.
        what: what it is, for the error message.

    Returns:
        The compiled model.

    Raises:
        InvalidArgumentError: MuJoCo refuses to compile it.
    """
    try:
        return spec.compile()
    except ValueError as exc:  # MuJoCo compile errors
        raise InvalidArgumentError(f"{what} does not compile: {exc}") from exc


def compose_model(
    elements: Sequence[SceneElement | MjcfFragment],
    options: SceneOptions | None = None,
    model_name: str = "haoi_scene",
) -> mujoco.MjModel:
    """:func:`compose_spec`, compiled (:func:`compile_spec`)."""
    return compile_spec(compose_spec(elements, options, model_name))
