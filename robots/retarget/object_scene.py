"""Retargeters for an object's ShadowHand scene, and sequences bound to their object motion.

A dataset sequence is retargeted in its object's canonical frame (the world frame of
``haoi_envs/<Category>-Shadow-v0``) at scale 1, with the object in the IK model: its geoms are
collision limits, and in the ``"object"`` mode the object is posed at each frame's joint values
(``object_q``) and its surface shapes the finger contact targets
(:mod:`robots.retarget.object_terms`). The demos builder (``robots.demos.builder``) builds plain
ones; ``benchmarks/bench_transfer.py`` compares the modes.

Example::

    rts = ObjectRetargeters()
    rt = rts.get("laptop", 10, "default", mode="object")
    result = BoundRetargeter.for_record(rt, record).retarget_mano(rot, pose, trans, shape)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from haoi_envs.mjcf import OBJECT_PREFIX
from robots.retarget.config import RetargetConfig
from robots.retarget.result import RetargetResult
from robots.retarget.retargeter import Retargeter


def object_retargeter(
    category: str, instance: int, variant: str | None, config: RetargetConfig | None = None
) -> Retargeter:
    """A retargeter whose IK model holds the ShadowHand and one object instance.

    Args:
        category: object category.
        instance: object instance.
        variant: object variant (``None`` or ``""``: the category's default).
        config: settings; ``RetargetConfig(scale=1.0)`` if None.

    Returns:
        The retargeter (object prefix :data:`~haoi_envs.mjcf.OBJECT_PREFIX`, as the ShadowHand
        envs).
    """
    from haoi_envs.objects import make_object
    from robots.shadow.model import build_shadow_scene

    obj = make_object(category, instance, variant=variant or None)
    model, names = build_shadow_scene([obj.to_element(OBJECT_PREFIX)])
    return Retargeter(config or RetargetConfig(scale=1.0), model=model, names=names, obj=obj)


class BoundRetargeter:
    """A retargeter and one sequence's object joint values: ``retarget_mano`` as the demos
    builder calls it, with the object posed per frame.

    Args:
        retargeter: the object's retargeter.
        object_q: (T, J) object joint values per frame, rad or m (None: the object at rest).
        object_start: (J,) where the replay starts the object (the record's ``start``).
    """

    def __init__(
        self,
        retargeter: Retargeter,
        object_q: np.ndarray | None,
        object_start: np.ndarray | None = None,
    ):
        self.retargeter = retargeter
        self.object_q = None if object_q is None else np.asarray(object_q, dtype=np.float64)
        self.object_start = (
            None if object_start is None else np.asarray(object_start, dtype=np.float64)
        )

    @classmethod
    def for_record(cls, retargeter: Retargeter, record: dict) -> BoundRetargeter:
        """Binds a dataset record's ``object_q`` and ``start`` (``HaoiLangDataset.raw``)."""
        return cls(retargeter, record["object_q"], record["start"])

    def retarget_mano(
        self,
        rot: np.ndarray,
        pose: np.ndarray,
        trans: np.ndarray,
        shape: np.ndarray | None = None,
        input_frame: str = "world",
    ) -> RetargetResult:
        """:meth:`Retargeter.retarget_mano` with the bound ``object_q``."""
        return self.retargeter.retarget_mano(
            rot, pose, trans, shape, input_frame=input_frame, object_q=self.object_q,
            object_start=self.object_start,
        )  # fmt: skip


class ObjectRetargeters:
    """One retargeter per (category, instance, variant, mode), built on first use."""

    def __init__(self, base: RetargetConfig | None = None):
        """Args:
        base: settings shared by every mode (``RetargetConfig(scale=1.0)`` if None).
        """
        self.base = base or RetargetConfig(scale=1.0)
        self._cache: dict[tuple[str, int, str, str, tuple], Retargeter] = {}

    def get(
        self,
        category: str,
        instance: int,
        variant: str | None,
        mode: str,
        overrides: tuple[tuple[str, Any], ...] = (),
    ) -> Retargeter:
        """The retargeter of an object in a mode (cached).

        Args:
            category: object category.
            instance: object instance.
            variant: object variant.
            mode: retargeting mode (``robots.retarget.config.MODES``).
            overrides: ``(RetargetConfig field, value)`` pairs over the base settings (the
                demos builder's refinements, ``robots.demos.refinement``).
        """
        key = (category, int(instance), variant or "", mode, tuple(overrides))
        if key not in self._cache:
            config = self.base.replace(mode=mode, **dict(overrides))
            self._cache[key] = object_retargeter(category, instance, variant, config)
        return self._cache[key]

    @staticmethod
    def demo_config(config: Any, category: str, mode: str) -> Any:
        """The tracking settings (a ``robots.demos.DemoBuildConfig``) for a category's
        sequences retargeted in a mode: the build's, with the expert's ``squeeze`` of
        :func:`robots.demos.config.tracking_squeeze`."""
        import dataclasses

        from robots.demos.config import tracking_squeeze

        return dataclasses.replace(config, squeeze=tracking_squeeze(category, mode, config.squeeze))
