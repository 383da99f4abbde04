"""Running a policy on a demo's episode (restarted from its spec), optionally with the expert."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from haoi_envs import demo_format as fmt
from haoi_envs.demo_format import EpisodeSpec
from policies.imitation import observations as ob
from policies.imitation.expert import ReferenceExpert
from policies.imitation.observations import Observations


@dataclass(frozen=True)
class Rollout:
    """One episode.

    Attributes:
        success: the env reported ``success`` (the instructed joint target reached).
        steps: env steps taken.
        observations: (steps, D) the states the actions were chosen in (for a ``state+points``
            env a dict of (steps, ...) arrays per key).
        expert_actions: (steps, A) the expert's labels of those states (empty without expert).
        joint_error: final distance of the moved joint to its goal, rad or m.
    """

    success: bool
    steps: int
    observations: Observations
    expert_actions: np.ndarray
    joint_error: float


def policy_action(policy, obs) -> np.ndarray:
    """The deterministic (mean) action of an SB3 policy for one observation (D,) (or the dict
    of a ``state+points`` env), clipped."""
    with torch.no_grad():
        x = ob.single(obs)
        a = policy.get_distribution(x).distribution.mean.numpy()[0]
    return np.clip(a, -1.0, 1.0).astype(np.float32)


def run_episode(
    policy,
    spec: EpisodeSpec,
    *,
    env=None,
    reference: np.ndarray | None = None,
    beta: float = 0.0,
    rng: np.random.Generator | None = None,
    seed: int = 0,
    on_step=None,
) -> Rollout:
    """Runs one episode from a spec's start.

    Args:
        policy: an SB3 policy (its mean action is taken), or ``None`` for the expert alone.
        spec: the episode.
        env: an env of ``spec`` to reuse (``None``: made and closed here).
        reference: (R, nu) the expert's targets; given, every state is labelled by the expert.
        beta: probability per step that the expert's action is executed instead of the
            policy's (needs ``reference``).
        rng: generator of the beta draws.
        seed: reset seed.
        on_step: called with the env after the reset and after every step (to render it).

    Returns:
        The rollout.

    Raises:
        ImitationError: a policy of another observation mode than the spec's env.
    """
    own = env is None
    env = fmt.make_env(spec) if own else env
    rng = rng or np.random.default_rng(seed)
    try:
        if policy is not None:
            ob.check_same_mode(policy.observation_space, env.observation_space, spec.env_id)
        u = env.unwrapped
        expert = ReferenceExpert(u, reference) if reference is not None else None
        obs, _ = fmt.reset_to(env, spec, seed=seed)
        if on_step is not None:
            on_step(env)
        seen, labels = [], []
        t, success, info = 0, False, {"joint_error": float("nan")}
        while True:
            a_exp = expert.action(t) if expert is not None else None
            if a_exp is not None:
                seen.append(obs)
                labels.append(a_exp)
            if policy is None or (a_exp is not None and beta > 0 and rng.random() < beta):
                a = a_exp
            else:
                a = policy_action(policy, obs)
            obs, _, term, trunc, info = env.step(a)
            if on_step is not None:
                on_step(env)
            t += 1
            success = success or bool(info["success"])
            if term or trunc:
                break
    finally:
        if own:
            env.close()
    A = int(np.prod(env.action_space.shape))
    return Rollout(
        success=success,
        steps=t,
        observations=ob.stack(seen, env.observation_space),
        expert_actions=np.asarray(labels, np.float32).reshape(-1, A),
        joint_error=float(info["joint_error"]),
    )
