"""Settings of ``haoi imitate``, saved as ``RUN/config.json``."""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path

from haoi_envs.config import JsonConfig, check_float, check_int
from haoi_envs.errors import InvalidArgumentError, check_choice

ALGOS = ("bc", "dagger", "bc+ppo", "ppo")
"""Learners of ``haoi imitate``: behaviour cloning, DAgger, PPO fine-tuning of the BC policy, PPO
from scratch (the control, at the same env-step budget)."""
VEC_ENVS = ("subproc", "dummy")
POINT_NET_ARCH = (64, 64)
"""Default widths of the shared per-point MLP of ``state+points`` policies
(:class:`~policies.imitation.point_features.StatePointsExtractor`)."""
CONFIG_FILE = "config.json"


@dataclass(frozen=True)
class ImitationConfig(JsonConfig):
    """One imitation run.

    Attributes:
        demos: the demos root (:mod:`haoi_envs.demo_format`).
        out: the run directory.
        algo: ``"bc"`` or ``"dagger"``.
        categories: categories to learn (``()``: every category with train demos).
        seed: seed of weights, batches and rollouts.
        epochs: passes over the data per fit (BC; and each DAgger round).
        batch_size: samples per gradient step.
        learning_rate: Adam's step size.
        net_arch: hidden layer widths of the policy and value networks.
        point_net_arch: demos of ``obs_mode="state+points"``: widths of the MLP shared by the
            object's points before their max-pool (the last: the size of the cloud's code
            beside the state); unused on ``"state"`` demos (the mode is the demos').
        log_std_init: initial log standard deviation of the Gaussian policy.
        ent_weight: weight of the entropy bonus in the BC loss.
        dagger_rounds: DAgger rounds after the BC round (each rolls out, relabels, refits).
        dagger_episodes: learner episodes rolled out per DAgger round.
        dagger_beta: probability that the expert's action is executed in round 1; it halves
            each round (the learner's is always what gets relabelled).
        max_steps: cap on the gradient steps of one fit (``None``: ``epochs`` decides); tests.
        ppo_timesteps: PPO's env-step budget (``bc+ppo`` and ``ppo``).
        n_envs: parallel envs of PPO.
        vec_env: ``"subproc"`` (one process per env) or ``"dummy"`` (all in this process).
        ppo_n_steps: steps per env per PPO rollout.
        ppo_learning_rate: PPO's Adam step size.
        ppo_log_std_init: initial log std of the PPO-from-scratch policy (exploration).
        demo_weight: ``bc+ppo``: initial weight of the demos' BC loss kept in PPO's objective
            (0: plain PPO fine-tuning).
        demo_decay: factor applied to that weight after every PPO update.
    """

    demos: str
    out: str
    algo: str = "bc"
    categories: tuple[str, ...] = ()
    seed: int = 0
    epochs: int = 30
    batch_size: int = 256
    learning_rate: float = 1e-3
    net_arch: tuple[int, ...] = (256, 256)
    point_net_arch: tuple[int, ...] = POINT_NET_ARCH
    log_std_init: float = -1.5
    ent_weight: float = 1e-3
    dagger_rounds: int = 4
    dagger_episodes: int = 20
    dagger_beta: float = 0.5
    max_steps: int | None = None
    ppo_timesteps: int = 20_000
    n_envs: int = 2
    vec_env: str = "subproc"
    ppo_n_steps: int = 256
    ppo_learning_rate: float = 3e-4
    ppo_log_std_init: float = -0.5
    demo_weight: float = 1.0
    demo_decay: float = 0.95

    def __post_init__(self) -> None:
        check_choice("algorithm", self.algo, ALGOS)
        check_choice("vec_env", self.vec_env, VEC_ENVS)
        for name in ("ppo_timesteps", "n_envs", "ppo_n_steps", "epochs", "batch_size",
                     "dagger_episodes"):  # fmt: skip
            check_int(name, getattr(self, name), 1)
        check_int("dagger_rounds", self.dagger_rounds, 0)
        check_float("dagger_beta", self.dagger_beta, 0.0, 1.0)
        for name in ("learning_rate", "ppo_learning_rate"):
            check_float(name, getattr(self, name), 0.0, open_lo=True)
        if not self.net_arch:
            raise InvalidArgumentError("net_arch must be positive widths, got ()")
        for w in self.net_arch:
            check_int("net_arch width", w, 1)
        if not self.point_net_arch:
            raise InvalidArgumentError("point_net_arch must be positive widths, got ()")
        for w in self.point_net_arch:
            check_int("point_net_arch width", w, 1)

    def replace_demos(self, demos: str, out: str) -> ImitationConfig:
        """The same settings on another demos set and run directory."""
        return replace(self, demos=demos, out=out)

    @classmethod
    def load(cls, run: str | os.PathLike) -> ImitationConfig:
        """Reads ``RUN/config.json``.

        Raises:
            InvalidArgumentError: no config there.
        """
        path = Path(run) / CONFIG_FILE if Path(run).is_dir() else Path(run)
        if not path.is_file():
            raise InvalidArgumentError(
                f"{str(run)!r} is not an imitation run directory (no {CONFIG_FILE}); train one "
                "with `haoi imitate --demos DEMOS --algo bc --out RUN`"
            )
        return cls.from_json(path.read_text())
