"""Behaviour cloning: supervised fitting of an SB3 ``ActorCriticPolicy`` to (obs, action) pairs."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from policies.imitation import observations as ob
from policies.imitation.observations import Observations, TensorObservations


def bc_loss(
    policy: ActorCriticPolicy, obs: TensorObservations, acts: torch.Tensor, ent_weight: float
) -> tuple[torch.Tensor, dict[str, float]]:
    """Negative log-likelihood of the expert's actions minus an entropy bonus.

    Args:
        policy: the policy.
        obs: (B, D) observations, or a dict of (B, ...) per key (``state+points``).
        acts: (B, A) expert actions.
        ent_weight: weight of the entropy bonus.

    Returns:
        The loss and its parts (``neglogp``, ``entropy``, ``mse`` of the mean action).
    """
    _, log_prob, entropy = policy.evaluate_actions(obs, acts)
    dist = policy.get_distribution(obs).distribution
    assert not isinstance(dist, list), "a Box action space has one torch distribution"
    mse = ((dist.mean - acts) ** 2).mean()
    ent = entropy.mean() if entropy is not None else torch.zeros(())
    loss = -log_prob.mean() - ent_weight * ent
    parts = {"neglogp": -log_prob.mean(), "entropy": ent, "mse": mse}
    return loss, {k: float(v.detach()) for k, v in parts.items()}


def fit(
    policy: ActorCriticPolicy,
    obs: Observations,
    acts: np.ndarray,
    *,
    epochs: int,
    batch_size: int,
    ent_weight: float,
    rng: np.random.Generator,
    max_steps: int | None = None,
    on_step: Callable[[int, dict[str, float]], None] | None = None,
) -> dict[str, float]:
    """Fits the policy by minibatch Adam (the policy's own optimizer).

    Args:
        policy: the policy (trained in place).
        obs: (N, D) observations, or a dict of (N, ...) arrays per key (``state+points``).
        acts: (N, A) expert actions.
        epochs: passes over the data.
        batch_size: samples per step.
        ent_weight: entropy bonus weight.
        rng: shuffling generator.
        max_steps: stop after this many gradient steps (``None``: all epochs).
        on_step: called after each step with its index and loss parts.

    Returns:
        The last step's loss parts (and ``steps``).
    """
    x = ob.to_tensor(obs)
    y = torch.as_tensor(np.asarray(acts), dtype=torch.float32)
    n = len(y)
    policy.set_training_mode(True)
    step = 0
    last: dict[str, float] = {}
    for _ in range(epochs):
        order = rng.permutation(n)
        for i in range(0, n, batch_size):
            b = order[i : i + batch_size]
            loss, last = bc_loss(policy, ob.take(x, b), y[b], ent_weight)
            policy.optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), 1.0)
            policy.optimizer.step()
            step += 1
            if on_step is not None:
                on_step(step, last)
            if max_steps is not None and step >= max_steps:
                policy.set_training_mode(False)
                return {**last, "steps": step}
    policy.set_training_mode(False)
    return {**last, "steps": step}
