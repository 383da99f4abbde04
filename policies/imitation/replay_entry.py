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
    """Runs the policy of ``run`` (mean actions) from the spec's start, in the run's
    observation mode (``policy.json``'s ``obs_mode`` and ``num_points`` replace the spec's).

    Args:
        run: a ``haoi imitate`` run directory (``policy.safetensors`` + ``policy.json``).
        spec: the episode (its env's state size must be the policy's).
        on_step: called with the env after the reset and after every step.

    Returns:
        ``success``, ``steps``, ``joint_error`` and the policy's ``algo``.

    Raises:
        ImitationError: no policy in ``run``, or one of another category or observation size.
    """
    from haoi_envs import demo_format as fmt
    from policies.imitation.checkpoint import load_policy
    from policies.imitation.errors import ImitationError
    from policies.imitation.observations import state_size
    from policies.imitation.rollout import run_episode

    policy, meta = load_policy(run)
    cats = list(meta.get("categories") or [])
    if cats and spec.category not in cats:
        raise ImitationError(
            f"the policy of {os.fspath(run)!r} was trained on {cats}, not {spec.category!r}: "
            "give a sequence of those categories or another --policy"
        )
    kwargs = {k: v for k, v in spec.env_kwargs.items() if k not in ("obs_mode", "num_points")}
    kwargs["obs_mode"] = meta["obs_mode"]
    if meta["obs_mode"] == "state+points":
        kwargs["num_points"] = int(meta["num_points"])
    spec = spec.replace(env_kwargs=kwargs)
    env = fmt.make_env(spec)
    try:
        size = state_size(env.observation_space)
        if size != int(meta["obs_size"]):
            raise ImitationError(
                f"the policy of {os.fspath(run)!r} reads {meta['obs_size']} observation values; "
                f"{spec.env_id} gives {size} (another env version)"
            )
        r = run_episode(policy, spec, env=env, on_step=on_step)
    finally:
        env.close()
    return {"success": r.success, "steps": r.steps, "joint_error": r.joint_error,
            "algo": str(meta.get("algo", "?"))}  # fmt: skip
