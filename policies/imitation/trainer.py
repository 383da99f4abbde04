"""``haoi imitate``: behaviour cloning and DAgger on haoi demonstrations.

BC fits an SB3 ``ActorCriticPolicy`` (Gaussian, tanh MLP, observations standardised with the
demos' statistics) to the demos' (observation, action) pairs by negative log-likelihood. DAgger
then runs rounds: the learner drives episodes restarted from the demos' specs (the expert's action
executed instead with probability beta, halving each round), the stored-reference expert labels
every visited state (:class:`~policies.imitation.expert.ReferenceExpert`), the labels join the
data and the policy is refitted. After every round the state is saved (``RUN/resume.pt``): a
killed run resumes from its last finished round.

The observation mode is the demos': ``obs_mode="state"`` demos train an ``ActorCriticPolicy`` on
the flat observation, ``obs_mode="state+points"`` ones a ``MultiInputActorCriticPolicy`` on the
env's dict observation (:mod:`policies.imitation.checkpoint`), recorded in ``policy.json``.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from haoi_envs.atomic import atomic_write, atomic_write_json
from policies.imitation import bc
from policies.imitation import observations as ob
from policies.imitation.checkpoint import make_policy_for, save_policy, set_statistics
from policies.imitation.config import CONFIG_FILE, ImitationConfig
from policies.imitation.demos import load_demos
from policies.imitation.errors import ImitationError
from policies.imitation.rollout import run_episode
from policies.tokenizer.scalar_log import ScalarLog

RESUME_FILE = "resume.pt"
LOG_FILE = "train_log.json"


@dataclass
class TrainSummary:
    """What a run did.

    Attributes:
        demos: demonstrations trained on.
        samples: (observation, action) pairs in the final fit.
        rounds: DAgger rounds done (0 for BC).
        gradient_steps: gradient steps in this process.
        env_steps: env steps of DAgger rollouts in this process.
        seconds: wall time of this process, s.
        rollout_success: per DAgger round, the success rate of its rollouts.
        resumed_from: the round a resumed run started after (-1: a fresh run).
    """

    demos: int
    samples: int = 0
    rounds: int = 0
    gradient_steps: int = 0
    env_steps: int = 0
    seconds: float = 0.0
    rollout_success: list[float] = field(default_factory=list)
    resumed_from: int = -1

    @property
    def env_steps_per_second(self) -> float:
        """DAgger env steps per second of this process's whole wall time (training included)."""
        return self.env_steps / self.seconds if self.seconds > 0 else 0.0


def _write_json(path: Path, obj) -> None:
    atomic_write_json(path, obj, sort_keys=True)


def _check_run_dir(config: ImitationConfig) -> bool:
    """Whether ``out`` holds an earlier run of this config to resume; refuses another one's."""
    run = Path(config.out)
    if not (run / CONFIG_FILE).is_file():
        return False
    old = ImitationConfig.load(run)
    if old.algo != config.algo:
        raise ImitationError(
            f"{config.out!r} holds a {old.algo!r} run, not {config.algo!r}: resume it with "
            f"--algo {old.algo} or give another --out"
        )
    if os.path.abspath(old.demos) != os.path.abspath(config.demos):
        raise ImitationError(
            f"{config.out!r} was trained on demos {old.demos!r}, not {config.demos!r}; give "
            "another --out"
        )
    return True


def train(config: ImitationConfig, progress: bool = True) -> TrainSummary:
    """Trains (or resumes) an imitation run and saves ``model.zip``, ``policy.safetensors`` and
    ``policy.json`` in ``config.out``.

    Raises:
        ImitationError: a run directory of another algorithm, demos set or observation mode.
        DemoFormatError: demos that are missing, not ours, or of another env version.
    """
    from tqdm import tqdm

    t0 = time.perf_counter()
    resume = _check_run_dir(config)
    run = Path(config.out)
    demos = load_demos(config.demos, "train", config.categories)
    run.mkdir(parents=True, exist_ok=True)
    _write_json(run / CONFIG_FILE, json.loads(config.to_json()))
    obs = ob.concat([ob.head(d.observations) for d in demos])
    acts = np.concatenate([d.actions for d in demos])
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    space = ob.space_of(obs)  # the demos' mode: a flat Box or the state+points Dict
    policy = make_policy_for(
        space, acts.shape[1], config.net_arch, config.log_std_init, config.learning_rate,
        point_net_arch=config.point_net_arch,
    )  # fmt: skip
    set_statistics(policy, obs)
    summary = TrainSummary(demos=len(demos))
    done = -1
    state_path = run / RESUME_FILE
    resumed_steps = None
    if resume and state_path.is_file():
        state = torch.load(state_path, weights_only=True)  # tensors and numbers: no code runs
        if isinstance(state["obs"], dict) != isinstance(obs, dict):
            saved = "'state+points'" if isinstance(state["obs"], dict) else "'state'"
            raise ImitationError(
                f"{config.out!r} holds a run on {saved} observations, not "
                f"{ob.describe(space)} ones (the demos were rebuilt in another mode): give "
                "another --out"
            )
        policy.load_state_dict(state["policy"])
        policy.optimizer.load_state_dict(state["optimizer"])
        obs, acts = ob.from_torch(state["obs"]), state["acts"].numpy()
        done = int(state["round"])
        rng = np.random.default_rng(state["rng_seed"])
        summary.rollout_success = list(state["rollout_success"])
        summary.resumed_from = done
        resumed_steps = int(state.get("gradient_steps", 0))
    # TensorBoard (RUN/tb), scalars.jsonl/csv and loss_curves.png, by gradient step; a resumed
    # run drops what the interrupted part logged after its last saved round.
    log = ScalarLog(str(run), after_step=resumed_steps)
    base = resumed_steps or 0  # gradient steps of the runs before this one
    rounds = config.dagger_rounds if config.algo == "dagger" else 0
    if config.algo == "ppo":
        done = max(done, 0)  # no BC round: PPO starts from fresh weights

    def save_state(r: int) -> None:
        state = {
            "round": r, "policy": policy.state_dict(),
            "optimizer": policy.optimizer.state_dict(), "obs": obs, "acts": acts,
            "rng_seed": int(rng.integers(2**31)), "rollout_success": summary.rollout_success,
            "gradient_steps": base + summary.gradient_steps,
        }  # fmt: skip
        state["obs"], state["acts"] = ob.to_torch(obs), torch.from_numpy(acts)
        atomic_write(state_path, lambda tmp: torch.save(state, tmp))

    def fit(desc: str) -> None:
        n_steps = config.epochs * -(-ob.length(obs) // config.batch_size)
        if config.max_steps is not None:
            n_steps = min(n_steps, config.max_steps)
        with tqdm(total=n_steps, desc=desc, unit="step", disable=not progress) as bar:

            def tick(step: int, parts: dict) -> None:
                bar.update(1)
                if step % 20 == 0:
                    bar.set_postfix(mse=f"{parts['mse']:.4f}")
                if step == 1 or step % 20 == 0 or step == n_steps:
                    scalars = {f"train/{k}": v for k, v in parts.items()}
                    log.add(base + summary.gradient_steps + step, scalars)

            out = bc.fit(
                policy, obs, acts, epochs=config.epochs, batch_size=config.batch_size,
                ent_weight=config.ent_weight, rng=rng, max_steps=config.max_steps, on_step=tick,
            )  # fmt: skip
        summary.gradient_steps += int(out["steps"])

    if done < 0:
        fit("bc")
        done = 0
        save_state(done)
    for r in range(done + 1, rounds + 1):
        beta = config.dagger_beta * 0.5 ** (r - 1)
        picks = rng.choice(len(demos), size=config.dagger_episodes, replace=True)
        new_obs, new_acts, ok = [], [], 0
        for k in tqdm(picks, desc=f"dagger {r}/{rounds} rollouts", disable=not progress):
            d = demos[int(k)]
            roll = run_episode(policy, d.spec, reference=d.reference, beta=beta, rng=rng, seed=0)
            new_obs.append(roll.observations)
            new_acts.append(roll.expert_actions)
            ok += roll.success
            summary.env_steps += roll.steps
        summary.rollout_success.append(ok / len(picks))
        log.add(base + summary.gradient_steps, {"dagger/rollout_success": ok / len(picks)})
        obs = ob.concat([obs, *new_obs])
        acts = np.concatenate([acts, *new_acts])
        fit(f"dagger {r}/{rounds} fit")
        save_state(r)
        done = r
    if config.algo in ("bc+ppo", "ppo"):
        from policies.imitation.ppo import run_ppo

        policy, steps, _ = run_ppo(
            config, [d.spec for d in demos],
            init_policy=policy if config.algo == "bc+ppo" else None,
            statistics=obs, progress=progress,
            demos=(obs, acts) if config.algo == "bc+ppo" else None,
        )  # fmt: skip
        summary.env_steps += steps
    summary.rounds = max(done, 0) if config.algo == "dagger" else 0
    summary.samples = ob.length(obs)
    env_ids = sorted({d.spec.env_id for d in demos})
    save_policy(
        run, policy,
        {"algo": config.algo, "net_arch": list(config.net_arch),
         "log_std_init": config.log_std_init, "env_ids": env_ids,
         "categories": sorted({d.spec.category for d in demos}), "demos": config.demos},
    )  # fmt: skip
    if summary.gradient_steps:
        log.plot()
    summary.seconds = time.perf_counter() - t0
    _write_json(run / LOG_FILE, {**summary.__dict__, "finished": True})
    return summary
