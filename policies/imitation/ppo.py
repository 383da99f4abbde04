"""PPO on demo episodes (stable-baselines3): fine-tuning a BC policy (with the demos kept in
the objective, DAPG-like: :class:`DemoAugmentedPPO`), or from scratch.

The envs restart the train demos' episodes (:class:`~policies.imitation.spec_env.SpecResetEnv`)
on ``SubprocVecEnv`` or ``DummyVecEnv`` with ``n_envs`` envs; the reward is the env's dense one.
A checkpoint (``RUN/ppo_checkpoint.zip``) is written after every rollout, so a killed run
resumes with the env steps it had left. TensorBoard logs go to ``RUN/tb``. Demos of
``obs_mode="state+points"`` give envs of dict observations and a ``"MultiInputPolicy"``
(:func:`~policies.imitation.checkpoint.policy_kwargs`).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

from haoi_envs.atomic import atomic_write
from policies.imitation import observations as ob
from policies.imitation.checkpoint import policy_kwargs, sb3_policy_name, set_statistics
from policies.imitation.config import ImitationConfig
from policies.imitation.observations import TensorObservations
from policies.imitation.spec_env import SpecResetEnv

CHECKPOINT_FILE = "ppo_checkpoint.zip"


class DemoAugmentedPPO(PPO):
    """PPO that keeps the demonstrations in its objective (DAPG-like).

    After each PPO update, ``demo_steps`` gradient steps of the BC loss (negative
    log-likelihood of the demos' actions, :func:`policies.imitation.bc.bc_loss`) scaled by a
    weight that starts at ``demo_weight`` and is multiplied by ``demo_decay`` every update, so
    the policy is held near the demonstrations early and left to the reward later. The demos
    are set with :meth:`set_demos` (they are not saved in the zip).
    """

    demo_obs: TensorObservations | None = None
    demo_acts: torch.Tensor | None = None
    demo_weight = 0.0
    demo_decay = 0.95
    demo_steps = 10
    demo_batch = 256

    def set_demos(self, obs, acts, weight: float, decay: float, steps: int = 10) -> None:
        """Sets the (N, D) observations (or their dict of ``state+points`` arrays) and (N, A)
        actions of the demos and the term's weight (``weight`` now, times ``decay`` per
        update)."""
        self.demo_obs = ob.to_tensor(obs)
        self.demo_acts = torch.as_tensor(acts, dtype=torch.float32)
        self.demo_weight, self.demo_decay, self.demo_steps = float(weight), float(decay), steps

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "demo_obs", "demo_acts"]

    def train(self) -> None:
        super().train()
        obs, acts = self.demo_obs, self.demo_acts  # set together by set_demos
        if obs is None or acts is None or self.demo_weight <= 1e-4:
            return
        from policies.imitation.bc import bc_loss

        n = len(acts)
        for _ in range(self.demo_steps):
            b = torch.randint(0, n, (min(self.demo_batch, n),))
            loss, _ = bc_loss(self.policy, ob.take(obs, b), acts[b], 0.0)
            self.policy.optimizer.zero_grad()
            (self.demo_weight * loss).backward()
            torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
        self.logger.record("train/demo_weight", self.demo_weight)
        self.demo_weight *= self.demo_decay


def _make(specs, seed):
    def thunk():
        return SpecResetEnv(specs, seed=seed)

    return thunk


class _Checkpoint(BaseCallback):
    def __init__(self, path: Path, bar=None):
        super().__init__()
        self.path, self.bar, self._last = path, bar, 0

    def _on_step(self) -> bool:
        if self.bar is not None:
            n = self.model.num_timesteps
            self.bar.update(n - self._last)
            self._last = n
        return True

    def _on_rollout_end(self) -> None:
        atomic_write(self.path, self.model.save, suffix=".zip")


def run_ppo(
    config: ImitationConfig,
    specs,
    init_policy=None,
    statistics=None,
    progress: bool = True,
    demos: tuple | None = None,
):
    """Trains PPO for ``config.ppo_timesteps`` env steps.

    Args:
        config: the run's settings.
        specs: the episodes to train on (the train demos' specs).
        init_policy: a policy whose weights start PPO (BC's); ``None``: fresh weights.
        statistics: (N, D) observations (or their dict of ``state+points`` arrays) whose mean
            and std standardise a fresh policy's input (the demos', so both PPO variants see
            the same inputs).
        progress: a tqdm bar over env steps.
        demos: (observations, actions) kept in the objective (``config.demo_weight``), or None.

    Returns:
        ``(policy, env_steps, seconds)``: the trained ``ActorCriticPolicy`` and this process's
        env steps and wall time (rollouts and updates).
    """
    from tqdm import tqdm

    run = Path(config.out)
    vec_cls = SubprocVecEnv if config.vec_env == "subproc" and config.n_envs > 1 else DummyVecEnv
    fns = [_make(specs, config.seed * 1000 + k) for k in range(config.n_envs)]
    venv = VecMonitor(vec_cls(fns))
    ckpt = run / CHECKPOINT_FILE
    t0 = time.perf_counter()
    try:
        if ckpt.is_file():
            model = DemoAugmentedPPO.load(ckpt, env=venv, device="cpu")
        else:
            log_std = config.log_std_init if init_policy is not None else config.ppo_log_std_init
            space = venv.observation_space
            kw = policy_kwargs(config.net_arch, log_std, space, config.point_net_arch)
            model = DemoAugmentedPPO(
                sb3_policy_name(space), venv, learning_rate=config.ppo_learning_rate,
                n_steps=config.ppo_n_steps, batch_size=min(256, config.ppo_n_steps * config.n_envs),
                n_epochs=5, gamma=0.99, gae_lambda=0.95, clip_range=0.2, ent_coef=0.0,
                policy_kwargs=kw, seed=config.seed,
                device="cpu", tensorboard_log=os.fspath(run / "tb"),
            )  # fmt: skip
            if init_policy is not None:
                model.policy.load_state_dict(init_policy.state_dict())
            elif statistics is not None:
                set_statistics(model.policy, statistics)
        if demos is not None and config.demo_weight > 0:
            updates = model.num_timesteps // (config.ppo_n_steps * config.n_envs)
            w = config.demo_weight * config.demo_decay**updates
            model.set_demos(demos[0], demos[1], w, config.demo_decay)
        start = model.num_timesteps
        left = max(0, config.ppo_timesteps - start)
        with tqdm(total=left, desc=config.algo, unit="step", disable=not progress) as bar:
            cb = _Checkpoint(ckpt, bar)
            cb._last = start
            if left:
                model.learn(left, callback=cb, reset_num_timesteps=False, progress_bar=False)
        steps = model.num_timesteps - start
    finally:
        venv.close()
    return model.policy, steps, time.perf_counter() - t0
