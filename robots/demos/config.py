"""Settings of ``haoi demos build``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from haoi_envs.config import JsonConfig, check_float, check_int
from haoi_envs.constants import CATEGORIES
from haoi_envs.data.schema import SPLITS
from haoi_envs.envs.env_observation import OBS_MODES
from haoi_envs.errors import InvalidArgumentError, check_choice
from robots.demos.expert import OVERSHOOT_SPAN

DEFAULT_REFINE = 4
"""How many physics-aware refinements a build tries by default (all of
``robots.demos.refinement.REFINEMENTS``)."""
OBJECT_MODE_SQUEEZE: dict[str, float] = {"stapler": 0.0, "scissors": 0.0, "eyeglasses": 0.0}
"""The expert's ``squeeze`` (rad) for the categories whose sequences the ``"object"`` retargeting
mode (``robots.retarget``) tracks better without it: their grasps are pinches, whose grip the
mode's pressed contacts already make (thumb included); an extra flexion of the four fingers
there pushes the index off the part. Other categories keep :attr:`DemoBuildConfig.squeeze`."""


def tracking_squeeze(category: str, mode: str, squeeze: float) -> float:
    """The expert's squeeze for a category's sequences retargeted in a mode.

    Args:
        category: object category.
        mode: retargeting mode (``robots.retarget.config.MODES``).
        squeeze: the build's squeeze (rad), used by the plain mode and the other categories.

    Returns:
        The squeeze (rad).
    """
    if mode == "object":
        return OBJECT_MODE_SQUEEZE.get(category, squeeze)
    return squeeze


@dataclass(frozen=True)
class DemoBuildConfig(JsonConfig):
    """What to build demonstrations from, and how.

    Attributes:
        data: the HAOI-Lang dataset directory.
        out: the demos root (:mod:`haoi_envs.demo_format`).
        categories: object categories.
        split: dataset split of the source sequences.
        limit: at most this many sequences per category, evenly spaced over the split (so
            every instance is represented; ``None``: all).
        workers: worker processes (1: in this process).
        squeeze: extra flexion (rad) added to the finger flexion targets so fingers retargeted
            onto the surface press on it (as ``robots.replay.physics_replay``).
        hold_steps: env steps after the reference's last frame during which it is held.
        obs_mode: the env's observation mode (``"state"`` or ``"state+points"``: the demos then
            store the env's Dict observations, the state and the object's labelled points).
        num_points: points N of the point cloud of ``"state+points"`` observations.
        generated: a directory of generated sequences to use instead of the dataset's
            (:mod:`robots.demos.generated`); their demos are labelled with ``split``.
        retarget_mode: how the source sequences are retargeted (``robots.retarget.config.MODES``):
            ``"object"`` (the default) with the object posed at each frame's joint values,
            contact targets on the moved part and the hand carried to the env's start;
            ``"keypoints"`` by keypoints alone (the baseline of ``benchmarks/bench_transfer.py``,
            which keeps fewer sequences). The expert's squeeze follows the mode
            (:func:`tracking_squeeze`).
        overshoot: after the reference's last frame the expert carries the hand on with the part
            as if the joint went on past the goal by this fraction of the task's motion
            (``robots.demos.expert.overshoot_tail``; 0: the last frame is held). The episode
            ends on success, so this only plays where the part lags behind the hand.
        noise: standard deviation of Gaussian noise added to the expert's actions before they
            are executed (DART, Laskey et al. 2017), in action units (the env's actions lie in
            [-1, 1]); the stored actions stay the expert's, at the states the noisy rollout
            visits, so a behaviour-cloned policy sees how the expert recovers from drift.
            Seeded by the sequence's index (the same build gives the same demos); 0: the
            expert's own rollout.
        refine: how many of the physics-aware refinements (``robots.demos.refinement``) a
            sequence the tracking lost is retargeted and tracked again with, in turn, until the
            object follows (``"object"`` mode only; 0: none). A build resumes only with the
            count it was started with (the sequences already tracked keep theirs).
    """

    data: str
    out: str
    categories: tuple[str, ...] = ("laptop",)
    split: str = "train"
    limit: int | None = None
    workers: int = 1
    squeeze: float = 0.2
    hold_steps: int = 40
    obs_mode: str = "state"
    num_points: int = 512
    generated: str | None = None
    retarget_mode: str = "object"
    overshoot: float = OVERSHOOT_SPAN
    noise: float = 0.0
    refine: int = DEFAULT_REFINE

    def __post_init__(self) -> None:
        from robots.retarget.config import MODES

        check_choice("retarget_mode", self.retarget_mode, MODES)
        if not self.categories:
            raise InvalidArgumentError("categories is empty; give at least one category")
        for c in self.categories:
            check_choice("category", c, CATEGORIES)
        check_choice("split", self.split, SPLITS)
        check_choice("obs_mode", self.obs_mode, OBS_MODES)
        if self.limit is not None:
            check_int("limit", self.limit, 1)
        check_int("workers", self.workers, 1)
        check_int("hold_steps", self.hold_steps, 0)
        check_int("num_points", self.num_points, 1)
        check_float("overshoot", self.overshoot, 0.0)
        check_float("noise", self.noise, 0.0)
        from robots.demos.refinement import REFINEMENTS

        check_int("refine", self.refine, 0, len(REFINEMENTS))

    def env_obs_kwargs(self) -> dict[str, Any]:
        """The ``gymnasium.make`` arguments of the observation mode: ``obs_mode``, and
        ``num_points`` with ``"state+points"``."""
        if self.obs_mode == "state+points":
            return {"obs_mode": self.obs_mode, "num_points": self.num_points}
        return {"obs_mode": self.obs_mode}
