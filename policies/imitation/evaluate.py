"""Success of an imitation policy on a split's episodes, per category, with Wilson intervals."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from haoi_envs import demo_format as fmt
from haoi_envs.stats import wilson
from policies.imitation.rollout import run_episode


@dataclass(frozen=True)
class CategoryResult:
    """Success of a policy on one category's episodes.

    Attributes:
        category: object category.
        episodes: episodes run.
        successes: episodes where the env reported success.
        expert_successes: of the same episodes, those the tracking expert solved (kept demos).
        instances: the distinct object instances run.
        seconds: wall time, s.
        env_steps: env steps taken.
    """

    category: str
    episodes: int
    successes: int
    expert_successes: int
    instances: tuple[int, ...]
    seconds: float
    env_steps: int

    @property
    def rate(self) -> float:
        """Success rate."""
        return self.successes / self.episodes if self.episodes else 0.0

    @property
    def interval(self) -> tuple[float, float]:
        """95 % Wilson interval of the success rate."""
        return wilson(self.successes, self.episodes)

    def line(self) -> str:
        """One line for a terminal."""
        lo, hi = self.interval
        return (
            f"{self.category:<11} success {self.rate:.3f} [{lo:.3f}, {hi:.3f}] "
            f"({self.successes}/{self.episodes}; instances {list(self.instances)}; expert "
            f"{self.expert_successes}/{self.episodes}; "
            f"{self.env_steps / max(self.seconds, 1e-9):.0f} env steps/s)"
        )


def episode_specs(root: str | os.PathLike, split: str, category: str, episodes: int):
    """Up to ``episodes`` restartable episodes of a split's category, evenly spaced over the
    attempted ones (kept or not; those the env refused are left out)."""
    specs = [s for s in fmt.read_episode_specs(root, split, category) if s.hand_qpos]
    if len(specs) > episodes:
        idx = sorted({round(float(x)) for x in np.linspace(0, len(specs) - 1, episodes)})
        specs = [specs[i] for i in idx]
    return specs


def evaluate(
    policy,
    root: str | os.PathLike,
    split: str,
    categories,
    episodes: int,
    progress=None,
    video_dir: str | os.PathLike | None = None,
) -> list[CategoryResult]:
    """Runs the policy on each category's episodes of a split (deterministic actions).

    Args:
        policy: an SB3 ``ActorCriticPolicy``.
        root: the demos root (its ``<split>/<category>.episodes.jsonl``).
        split: ``"test"`` for unseen instances.
        categories: categories to run.
        episodes: episodes per category (at most the attempted ones).
        progress: a callable called after each episode (a progress bar's ``update``), or None.
        video_dir: where to write ``<category>_success.mp4`` and ``<category>_failure.mp4``
            (the first episode of each outcome, replayed with rendering), or None.

    Returns:
        One result per category.
    """
    import time

    out = []
    for c in categories:
        specs = episode_specs(root, split, c, episodes)
        t0, ok, steps = time.perf_counter(), 0, 0
        env, key = None, None
        first: dict[bool, fmt.EpisodeSpec] = {}
        for s in specs:
            k = (s.env_id, tuple(sorted(s.env_kwargs.items())), s.max_steps)
            if k != key:
                if env is not None:
                    env.close()
                env, key = fmt.make_env(s), k
            r = run_episode(policy, s, env=env)
            ok += r.success
            steps += r.steps
            first.setdefault(r.success, s)
            if progress is not None:
                progress()
        if env is not None:
            env.close()
        seconds = time.perf_counter() - t0
        if video_dir is not None:
            from policies.imitation.video import record_episode

            for success, s in first.items():
                name = "success" if success else "failure"
                record_episode(policy, s, os.path.join(video_dir, f"{c}_{name}.mp4"))
        out.append(
            CategoryResult(
                category=c,
                episodes=len(specs),
                successes=ok,
                expert_successes=sum(s.kept for s in specs),
                instances=tuple(sorted({int(s.env_kwargs["instance"]) for s in specs})),
                seconds=seconds,
                env_steps=steps,
            )
        )
    return out
