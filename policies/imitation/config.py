"""Settings of ``haoi imitate``, saved as ``RUN/config.json``."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from haoi_envs.errors import InvalidArgumentError, check_choice

ALGOS = ("bc", "dagger", "bc+ppo", "ppo")
"""Learners of ``haoi imitate``: behaviour cloning, DAgger, PPO fine-tuning of the BC policy, PPO
from scratch (the control, at the same env-step budget)."""
VEC_ENVS = ("subproc", "dummy")
CONFIG_FILE = "config.json"


@dataclass(frozen=True)
class ImitationConfig:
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
        for name in ("ppo_timesteps", "n_envs", "ppo_n_steps"):
            if getattr(self, name) < 1:
                raise InvalidArgumentError(f"{name} must be at least 1, got {getattr(self, name)}")
        for name in ("epochs", "batch_size", "dagger_episodes"):
            if getattr(self, name) < 1:
                raise InvalidArgumentError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.dagger_rounds < 0:
            raise InvalidArgumentError(f"dagger_rounds must be >= 0, got {self.dagger_rounds}")
        if not 0.0 <= self.dagger_beta <= 1.0:
            raise InvalidArgumentError(f"dagger_beta must be in [0, 1], got {self.dagger_beta}")
        if not self.learning_rate > 0:
            raise InvalidArgumentError(f"learning_rate must be positive, got {self.learning_rate}")
        if not self.net_arch or min(self.net_arch) < 1:
            raise InvalidArgumentError(f"net_arch must be positive widths, got {self.net_arch}")

    def to_json(self) -> str:
        """The config as JSON."""
        return json.dumps(asdict(self), sort_keys=True, indent=1)

    def replace_demos(self, demos: str, out: str) -> ImitationConfig:
        """The same settings on another demos set and run directory."""
        d = asdict(self)
        d.update(demos=demos, out=out)
        return ImitationConfig.from_dict(d)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ImitationConfig:
        """Inverse of ``asdict`` (lists become tuples)."""
        d = dict(d)
        d["categories"] = tuple(d.get("categories", ()))
        d["net_arch"] = tuple(d.get("net_arch", (256, 256)))
        return cls(**d)

    @classmethod
    def load(cls, run: str | Path) -> ImitationConfig:
        """Reads ``RUN/config.json``.

        Raises:
            InvalidArgumentError: no config there.
        """
        path = Path(run) / CONFIG_FILE
        if not path.is_file():
            raise InvalidArgumentError(
                f"{str(run)!r} is not an imitation run directory (no {CONFIG_FILE}); train one "
                "with `haoi imitate --demos DEMOS --algo bc --out RUN`"
            )
        return cls.from_dict(json.loads(path.read_text()))
