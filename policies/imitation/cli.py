"""``haoi imitate`` (BC, DAgger) and ``haoi eval-policy`` (success on unseen instances)."""

from __future__ import annotations

import argparse
import functools

from haoi_envs.cli.outputs import add_quiet_argument
from haoi_envs.config import field_default
from haoi_envs.constants import CATEGORIES
from haoi_envs.data.schema import SPLITS
from policies.imitation.config import ALGOS, VEC_ENVS, ImitationConfig


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``imitate --demos DEMOS --algo bc|dagger --out RUN``."""
    p = subparsers.add_parser(
        "imitate",
        help="train a ShadowHand controller from demonstrations (BC, DAgger, BC+PPO, PPO)",
        description=(
            "Behaviour cloning on a stable-baselines3 ActorCriticPolicy, DAgger with the "
            "demos' stored-reference tracking expert, PPO fine-tuning of the BC policy (bc+ppo) "
            "or PPO from scratch (ppo) on the demos' episodes. Writes RUN/model.zip (PPO.load), "
            "RUN/policy.safetensors + policy.json and RUN/config.json; an interrupted run "
            "resumes from its last finished round when started again with the same --out."
        ),
    )
    p.add_argument("--demos", required=True, help="demos root (haoi demos build --out)")
    p.add_argument("--algo", choices=ALGOS, default="bc")
    p.add_argument("--out", required=True, help="run directory")
    p.add_argument("--categories", nargs="+", default=[], choices=CATEGORIES)
    d = functools.partial(field_default, ImitationConfig)
    p.add_argument("--seed", type=int, default=d("seed"))
    p.add_argument("--epochs", type=int, default=d("epochs"), help="passes over the data per fit")
    p.add_argument("--batch-size", type=int, default=d("batch_size"))
    p.add_argument("--lr", type=float, default=d("learning_rate"), help="Adam learning rate")
    p.add_argument("--net-arch", type=int, nargs="+", default=list(d("net_arch")))
    p.add_argument("--point-net-arch", type=int, nargs="+", default=list(d("point_net_arch")),
                   help="state+points demos: widths of the MLP shared by the points before "
                   "their max-pool")  # fmt: skip
    p.add_argument("--dagger-rounds", type=int, default=d("dagger_rounds"))
    p.add_argument("--dagger-episodes", type=int, default=d("dagger_episodes"),
                   help="rollouts per round")  # fmt: skip
    p.add_argument("--dagger-beta", type=float, default=d("dagger_beta"))
    p.add_argument("--ppo-timesteps", type=int, default=d("ppo_timesteps"),
                   help="PPO env-step budget")  # fmt: skip
    p.add_argument("--n-envs", type=int, default=d("n_envs"), help="PPO's parallel envs")
    p.add_argument("--vec-env", choices=VEC_ENVS, default=d("vec_env"))
    add_quiet_argument(p)
    p.set_defaults(func=run_imitate)


def run_imitate(args: argparse.Namespace) -> int:
    """Runs ``haoi imitate``; returns the exit code."""
    from policies.imitation.config import ImitationConfig
    from policies.imitation.trainer import train

    config = ImitationConfig(
        demos=args.demos, out=args.out, algo=args.algo, categories=tuple(args.categories),
        seed=args.seed, epochs=args.epochs, batch_size=args.batch_size, learning_rate=args.lr,
        net_arch=tuple(args.net_arch), point_net_arch=tuple(args.point_net_arch),
        dagger_rounds=args.dagger_rounds,
        dagger_episodes=args.dagger_episodes, dagger_beta=args.dagger_beta,
        ppo_timesteps=args.ppo_timesteps, n_envs=args.n_envs, vec_env=args.vec_env,
    )  # fmt: skip
    s = train(config, progress=not args.quiet)
    print(
        f"{config.algo}: {s.demos} demos, {s.samples} samples, {s.gradient_steps} gradient "
        f"steps, {s.rounds} DAgger rounds, {s.env_steps} env steps "
        f"({s.env_steps_per_second:.0f}/s), {s.seconds:.1f} s -> {config.out}/model.zip"
    )
    if s.rollout_success:
        print(
            "DAgger rollout success per round: " + ", ".join(f"{x:.2f}" for x in s.rollout_success)
        )
    return 0


def register_eval_policy(subparsers: argparse._SubParsersAction, name: str = "eval-policy") -> None:
    """Adds ``NAME --run RUN [--split test] [--episodes N] [--categories ...]`` (``haoi
    eval-policy``, and ``haoi eval policy`` under the ``eval`` group)."""
    p = subparsers.add_parser(
        name,
        help="success rate of an imitation policy on a split's episodes, per category",
        description=(
            "Runs the policy (mean actions) on episodes restarted from the split's attempted "
            "demos (DEMOS/<split>/<category>.episodes.jsonl, kept or not; the test split holds "
            "unseen instances) and prints the success rate per category with a 95% Wilson "
            "interval, beside the tracking expert's on the same episodes."
        ),
    )
    p.add_argument("--run", required=True, help="run directory (haoi imitate --out)")
    p.add_argument("--split", default="test", choices=SPLITS)
    p.add_argument("--episodes", type=int, default=100, help="episodes per category (at most)")
    p.add_argument("--categories", nargs="+", default=[], choices=CATEGORIES)
    p.add_argument("--demos", default=None, help="demos root (default: the run's)")
    p.add_argument(
        "--video", default=None, metavar="DIR",
        help="also write <category>_success.mp4 and <category>_failure.mp4 rollouts here",
    )  # fmt: skip
    add_quiet_argument(p)
    p.set_defaults(func=run_eval_policy)


def run_eval_policy(args: argparse.Namespace) -> int:
    """Runs ``haoi eval-policy``; returns the exit code."""
    from tqdm import tqdm

    from haoi_envs.errors import InvalidArgumentError
    from policies.imitation.checkpoint import load_policy
    from policies.imitation.evaluate import episode_specs, evaluate, wilson

    if args.episodes < 1:
        raise InvalidArgumentError(f"--episodes must be at least 1, got {args.episodes}")
    policy, meta = load_policy(args.run)
    demos = args.demos or meta["demos"]
    cats = list(args.categories) or list(meta["categories"])
    total = sum(len(episode_specs(demos, args.split, c, args.episodes)) for c in cats)
    with tqdm(total=total, desc="episodes", disable=args.quiet) as bar:
        results = evaluate(
            policy, demos, args.split, cats, args.episodes, progress=bar.update,
            video_dir=args.video,
        )  # fmt: skip
    print(f"{meta['algo']} policy {args.run} on the {args.split!r} split:")
    for r in results:
        print("  " + r.line())
    k, n = sum(r.successes for r in results), sum(r.episodes for r in results)
    if len(results) > 1:
        mean = sum(r.rate for r in results) / len(results)
        lo, hi = wilson(k, n)
        print(
            f"  mean over {len(results)} categories {mean:.3f}; pooled {k}/{n} [{lo:.3f}, {hi:.3f}]"
        )
    return 0
