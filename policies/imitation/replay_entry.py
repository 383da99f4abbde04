"""``haoi replay --policy RUN``: a trained imitation policy runs one episode for the replay.

The replay command (``robots.replay.cli``) builds the episode from a dataset sequence and its
retargeting, and films it; it reaches this function through the ``haoi.policy_runners`` entry
point group (``robots`` does not import ``policies``).
"""

from __future__ import annotations

import os
from collections.abc import Callable

from haoi_envs.demo_format import EpisodeSpec


def run_policy_episode(
    run: str | os.PathLike, spec: EpisodeSpec, on_step: Callable | None = None
) -> dict:
    """Runs the policy of ``run`` (mean actions) from the spec's start.

    Args:
        run: a ``haoi imitate`` run directory (``policy.safetensors`` + ``policy.json``).
        spec: the episode (its env's observation size must be the policy's).
        on_step: called with the env after the reset and after every step.

    Returns:
        ``success``, ``steps``, ``joint_error`` and the policy's ``algo``.

    Raises:
        ImitationError: no policy in ``run``, or one of another category or observation size.
    """
    from haoi_envs import demo_format as fmt
    from policies.imitation.checkpoint import load_policy
    from policies.imitation.errors import ImitationError
    from policies.imitation.rollout import run_episode

    policy, meta = load_policy(run)
    cats = list(meta.get("categories") or [])
    if cats and spec.category not in cats:
        raise ImitationError(
            f"the policy of {os.fspath(run)!r} was trained on {cats}, not {spec.category!r}: "
            "give a sequence of those categories or another --policy"
        )
    env = fmt.make_env(spec)
    try:
        size = int(env.observation_space.shape[0])
        if size != int(meta["obs_size"]):
            raise ImitationError(
                f"the policy of {os.fspath(run)!r} reads {meta['obs_size']} observation values; "
                f"{spec.env_id} gives {size} (another env version or observation mode)"
            )
        r = run_episode(policy, spec, env=env, on_step=on_step)
    finally:
        env.close()
    return {"success": r.success, "steps": r.steps, "joint_error": r.joint_error,
            "algo": str(meta.get("algo", "?"))}  # fmt: skip
