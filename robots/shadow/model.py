"""Building ShadowHand models: standalone, or attached into a scene beside other elements.

The floating ShadowHand (a ``mujoco.MjSpec`` edited in code by :mod:`robots.shadow.hand_xml`) has
its own defaults, assets, tendons and mesh paths; it is a :class:`haoi_envs.scene.SceneElement`
(:func:`shadow_element`) that :mod:`haoi_envs.scene` attaches under its prefix
(``mujoco.MjSpec.attach`` prefixes every name, default classes and assets included), like every
other scene element.

Example::

    model, names = build_shadow_scene([obj.to_element()])
    data = mujoco.MjData(model)
    data.ctrl[:3] = (0.3, 0.0, 0.2)  # wrist position targets, metres
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import mujoco

from haoi_envs.errors import InvalidArgumentError
from haoi_envs.mjcf import MjcfFragment, SceneOptions
from haoi_envs.scene import SceneElement, compile_spec, compose_spec
from robots.shadow.hand_xml import (
    HAND_FRAME_SITE,
    PALM_SITE,
    WRAPPER_BODY,
    WRIST_JOINTS,
    shadow_hand_spec,
)
from robots.shadow.keypoints import keypoint_site_names
from robots.shadow.names import ShadowNames

DEFAULT_PREFIX = "shadow/"
COUPLING_TENDON_SUFFIX = "J1c"
"""The Shadow's J1/J0 coupling tendons are named ``T_<finger>J1c``."""
STANDALONE_MODEL_NAME = "shadow_hand"


def _check_prefix(prefix: str) -> None:
    if not isinstance(prefix, str) or not prefix or any(c.isspace() for c in prefix):
        raise InvalidArgumentError(
            f"invalid name prefix {prefix!r}: give a non-empty string without spaces, "
            f"e.g. {DEFAULT_PREFIX!r}"
        )


@functools.lru_cache(maxsize=1)
def _unprefixed_model() -> mujoco.MjModel:
    return shadow_hand_spec().compile()


def _names(model: mujoco.MjModel, obj: mujoco.mjtObj, count: int) -> list[str]:
    return [mujoco.mj_id2name(model, obj, i) for i in range(count)]


def shadow_names(prefix: str = DEFAULT_PREFIX) -> ShadowNames:
    """The names of the ShadowHand elements for a given prefix.

    Args:
        prefix: the prefix the hand was attached with.

    Returns:
        The prefixed names (see :class:`ShadowNames`).
    """
    _check_prefix(prefix)
    m = _unprefixed_model()
    joints = _names(m, mujoco.mjtObj.mjOBJ_JOINT, m.njnt)
    geoms = _names(m, mujoco.mjtObj.mjOBJ_GEOM, m.ngeom)
    tendons = _names(m, mujoco.mjtObj.mjOBJ_TENDON, m.ntendon)
    collision = [g for i, g in enumerate(geoms) if m.geom_contype[i] or m.geom_conaffinity[i]]
    coupling = [
        t
        for i, t in enumerate(tendons)
        if t.endswith(COUPLING_TENDON_SUFFIX) and m.tendon_num[i] == 2
    ]
    return ShadowNames(
        prefix=prefix,
        wrapper_body=prefix + WRAPPER_BODY,
        wrist_joint_names=tuple(prefix + j for j in WRIST_JOINTS),
        finger_joint_names=tuple(prefix + j for j in joints if j not in WRIST_JOINTS),
        actuator_names=tuple(prefix + a for a in _names(m, mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu)),
        keypoint_site_names=keypoint_site_names(prefix),
        palm_site=prefix + PALM_SITE,
        hand_frame_site=prefix + HAND_FRAME_SITE,
        geom_names=tuple(prefix + g for g in geoms),
        collision_geom_names=tuple(prefix + g for g in collision),
        coupling_tendon_names=tuple(prefix + t for t in coupling),
    )


def shadow_spec() -> mujoco.MjSpec:
    """The floating ShadowHand as a spec whose names carry no prefix.

    Returns:
        A new uncompiled spec (:func:`robots.shadow.hand_xml.shadow_hand_spec`); its MJCF text
        is :func:`robots.shadow.hand_xml.shadow_hand_xml`.
    """
    return shadow_hand_spec()


def shadow_element(prefix: str = DEFAULT_PREFIX) -> SceneElement:
    """The floating ShadowHand as a scene element attached under ``prefix``.

    Args:
        prefix: prefix of every hand name.

    Returns:
        The element (:func:`shadow_spec`, ``prefix``).

    Raises:
        InvalidArgumentError: the prefix is invalid.
    """
    _check_prefix(prefix)
    return SceneElement(shadow_spec(), prefix)


def build_shadow_spec(
    prefix: str = DEFAULT_PREFIX, options: SceneOptions | None = None
) -> mujoco.MjSpec:
    """The standalone floating ShadowHand as an editable spec (no floor, no other bodies).

    Args:
        prefix: prefix of every hand name.
        options: physics options; the project's defaults (2 ms, implicitfast, elliptic cone).

    Returns:
        An uncompiled ``mujoco.MjSpec``; ``spec.compile()`` gives the model.
    """
    opts = options or SceneOptions(floor=False)
    return compose_spec([shadow_element(prefix)], opts, model_name=STANDALONE_MODEL_NAME)


def build_shadow_scene(
    fragments: Sequence[SceneElement | MjcfFragment] = (),
    prefix: str = DEFAULT_PREFIX,
    options: SceneOptions | None = None,
) -> tuple[mujoco.MjModel, ShadowNames]:
    """Compiles a scene of other elements with the floating ShadowHand attached after them.

    Args:
        fragments: the other scene elements (objects): :class:`~haoi_envs.scene.SceneElement` s
            (e.g. ``obj.to_element()``) or MJCF fragments whose names carry their own prefixes
            (fragments first; the parameter keeps its old name).
        prefix: prefix of every hand name; must not clash with the other elements' names.
        options: physics options (:class:`haoi_envs.mjcf.SceneOptions`; floor included by
            default).

    Returns:
        The compiled model and the hand's names in it.

    Raises:
        InvalidArgumentError: if the prefix is invalid or the scene does not compile (e.g. a
            name clash between an element and the hand).
    """
    hand = shadow_element(prefix)
    what = f"the ShadowHand scene (prefix {prefix!r})"
    try:
        spec = compose_spec([*fragments, hand], options)
    except InvalidArgumentError as exc:
        raise InvalidArgumentError(f"{what} does not compile: {exc}") from exc
    return compile_spec(spec, what), shadow_names(prefix)


def build_shadow_model(prefix: str = DEFAULT_PREFIX) -> tuple[mujoco.MjModel, ShadowNames]:
    """Compiles the standalone floating ShadowHand.

    Args:
        prefix: prefix of every hand name.

    Returns:
        The compiled model and the hand's names in it.
    """
    return build_shadow_spec(prefix).compile(), shadow_names(prefix)
