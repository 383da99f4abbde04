"""Imitation learning on the ShadowHand, end to end, in one run.

    python benchmarks/bench_imitation.py --data DIR --out OUT [--categories laptop]
        [--train-limit 100] [--test-limit 50] [--episodes 50] [--algos bc dagger] [--workers 2]
        [--lm RUN [--gen-decoding greedy sampled]] [--demo-noise 0.2] [--test-data DIR2]

Prints, per category:

1. demos: ``haoi demos build`` of the train and test splits (``limit`` sequences each, evenly
   spaced): sequences/min and kept demos/min of this run, the kept fraction;
2. the env's raw step rate (one process, the tracking expert driving a train episode) against
   the training throughput of DAgger and PPO (their env steps per second of their whole wall
   time, fitting included; PPO on ``--n-envs`` SubprocVecEnv workers), the ratio measured in
   the same run;
3. per learner (BC, DAgger, BC+PPO, PPO at the same env-step budget): wall time and the success
   rate on the test split's episodes (unseen instances; every attempted test sequence, kept or
   not, restarted from its first retargeted frame) with a 95% Wilson interval, beside the
   tracking expert's on the same episodes.

``--demo-noise N`` builds the train demos (real and generated) with DART noise of std N on the
expert's executed actions (``haoi demos build --noise``; the test episodes are the same);
``--gen-retries R`` draws up to R more proposals (sampled) for each train task whose generated
demo the tracking check lost, as the synthesis drew more grasps than it kept;
``--test-data DIR2`` takes the test episodes from another build of the same instances (e.g.
``haoi data build --splits test --grasps-per-instance 160``: at least 100 test episodes where
the main build's test split holds fewer sequences).

Everything is written under OUT (demos, runs); a rerun resumes the demos and finished runs.
Targets (issue 14): >= 0.8 success on unseen laptops, >= 0.6 averaged over seven categories.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np

from haoi_envs import demo_format as fmt
from haoi_envs.constants import CATEGORIES
from policies.imitation import ALGOS, ImitationConfig, evaluate, load_policy, train
from policies.imitation.demos import load_category
from robots.demos import DemoBuildConfig, build_demos


def raw_step_rate(demos: str, category: str, steps: int = 400) -> float:
    """Env steps/s of one env, the stored expert actions of a train demo replayed in a loop."""
    d = load_category(demos, "train", category)[0]
    env = fmt.make_env(d.spec.replace(max_steps=10**6))
    fmt.reset_to(env, d.spec, seed=0)
    t0 = time.perf_counter()
    for k in range(steps):
        _, _, term, trunc, _ = env.step(d.actions[k % len(d.actions)])
        if k % len(d.actions) == len(d.actions) - 1:
            fmt.reset_to(env, d.spec, seed=0)
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--data", required=True, help="HAOI-Lang dataset directory")
    p.add_argument("--out", required=True, help="output directory (demos, runs)")
    p.add_argument("--categories", nargs="+", default=["laptop"], choices=CATEGORIES)
    p.add_argument("--train-limit", type=int, default=100)
    p.add_argument("--test-limit", type=int, default=50)
    p.add_argument("--episodes", type=int, default=50, help="test episodes per category")
    p.add_argument("--algos", nargs="+", default=["bc", "dagger"], choices=ALGOS)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--dagger-rounds", type=int, default=4)
    p.add_argument("--dagger-episodes", type=int, default=25)
    p.add_argument("--ppo-timesteps", type=int, default=20_000, help="bc+ppo and ppo budget")
    p.add_argument("--n-envs", type=int, default=2, help="PPO's envs (SubprocVecEnv)")
    p.add_argument(
        "--lm", default=None, metavar="RUN",
        help="a `haoi train lm` run: also learn from its sequences generated for the same train "
        "tasks (instruction, object, start) and compare with learning from the real ones",
    )  # fmt: skip
    p.add_argument(
        "--gen-decoding", nargs="+", default=["greedy"], choices=["greedy", "sampled"],
        help="how --lm decodes its sequences: greedy (the plans a controller executes) and/or "
        "sampled (the default sampling, one seed per task); each its own demos and rows",
    )  # fmt: skip
    p.add_argument(
        "--demo-noise", type=float, default=0.0, metavar="N",
        help="train demos (real and generated) built with DART noise of this std on the "
        "expert's executed actions (haoi demos build --noise); default 0",
    )  # fmt: skip
    p.add_argument(
        "--gen-retries", type=int, default=0, metavar="R",
        help="with --lm: up to R more proposals (sampled) for each train task whose generated "
        "demo the tracking check did not keep; default 0",
    )  # fmt: skip
    p.add_argument(
        "--test-data", default=None, metavar="DIR2",
        help="take the test episodes from this build's test split (the same instances; e.g. "
        "haoi data build --splits test --grasps-per-instance 160) instead of --data's",
    )  # fmt: skip
    args = p.parse_args()

    noise = f"_noise{args.demo_noise:g}" if args.demo_noise else ""
    demos = os.path.join(args.out, "demos" + noise)  # the train demos
    tests = os.path.join(args.out, "demos_test" if args.test_data else "demos")
    print("== demos (haoi demos build)")
    for split, limit, root, data, dart in (
        ("train", args.train_limit, demos, args.data, args.demo_noise),
        ("test", args.test_limit, tests, args.test_data or args.data, 0.0),
    ):
        cfg = DemoBuildConfig(
            data=data, out=root, categories=tuple(args.categories), split=split,
            limit=limit, workers=args.workers, noise=dart,
        )  # fmt: skip
        s = build_demos(cfg, progress=False)
        print(f"-- {split}")
        print("\n".join(s.lines()))

    gen_demos: dict[str, str] = {}
    if args.lm:
        from tqdm import tqdm

        from policies.imitation.generated import source_index, write_generated
        from policies.lm.generate import DEFAULT_SAMPLING
        from robots.demos.builder import sequence_indices

        tasks = {  # the real train tasks the generated sequences are asked for
            c: sequence_indices(
                DemoBuildConfig(data=args.data, out=demos, categories=(c,), limit=args.train_limit),
                c,
            )
            for c in args.categories
        }
        for decoding in args.gen_decoding:
            # the greedy set keeps its first name, so earlier runs resume
            tag = "" if decoding == "greedy" else f"_{decoding}"
            gen_dir = os.path.join(args.out, "generated" + tag)
            sampling = None if decoding == "greedy" else DEFAULT_SAMPLING
            print(f"\n== generated sequences ({args.lm}, {decoding}, one per real train task)")
            for c in args.categories:
                idx = tasks[c]
                t0 = time.perf_counter()
                with tqdm(total=len(idx), desc=f"generate {c}", disable=True) as bar:
                    write_generated(args.lm, args.data, "train", c, idx, gen_dir, bar.update,
                                    sampling=sampling)  # fmt: skip
                print(f"{c}: {len(idx)} sequences in {time.perf_counter() - t0:.1f} s")
            gen_demos[decoding] = os.path.join(args.out, "demos_generated" + tag + noise)
            cfg = DemoBuildConfig(
                data=args.data, out=gen_demos[decoding], categories=tuple(args.categories),
                split="train", workers=args.workers, generated=gen_dir, noise=args.demo_noise,
            )  # fmt: skip
            s = build_demos(cfg, progress=False)
            print("\n".join(s.lines()))
            for attempt in range(1, args.gen_retries + 1):
                # tasks whose proposals were all lost by the tracking check: one more, sampled,
                # beside the earlier ones in a folder of their own (a demos root is resumed by
                # file order, so no folder changes once its demos are built), and the demos
                # built again from it
                print(f"-- attempt {attempt + 1} for the tasks without a kept demo")
                previous, gen_dir = gen_dir, f"{gen_dir}_attempts{attempt + 1}"
                os.makedirs(gen_dir, exist_ok=True)
                for f in os.listdir(previous):
                    if not os.path.exists(os.path.join(gen_dir, f)):
                        os.link(os.path.join(previous, f), os.path.join(gen_dir, f))
                for c in args.categories:
                    kept = {
                        source_index(sp.extra["source_file"])
                        for sp in fmt.read_episode_specs(gen_demos[decoding], "train", c)
                        if sp.kept
                    }
                    todo = [i for i in tasks[c] if i not in kept]
                    write_generated(args.lm, args.data, "train", c, todo, gen_dir,
                                    attempt=attempt)  # fmt: skip
                    print(f"{c}: {len(todo)} more proposals")
                gen_demos[decoding] = os.path.join(
                    args.out, f"demos_generated{tag}{noise}_attempts{attempt + 1}"
                )
                cfg = dataclasses.replace(cfg, out=gen_demos[decoding], generated=gen_dir)
                s = build_demos(cfg, progress=False)
                print("\n".join(s.lines()))

    rates = []
    for c in args.categories:
        print(f"\n== {c}")
        raw = raw_step_rate(demos, c)
        print(f"env raw step rate (1 process, expert actions): {raw:.0f} steps/s")
        for algo in args.algos:
            run = os.path.join(args.out, "runs", f"{c}-{algo}{noise.replace('_', '-')}")
            cfg = ImitationConfig(
                demos=demos, out=run, algo=algo, categories=(c,), epochs=args.epochs,
                dagger_rounds=args.dagger_rounds, dagger_episodes=args.dagger_episodes,
                ppo_timesteps=args.ppo_timesteps, n_envs=args.n_envs,
            )  # fmt: skip
            t0 = time.perf_counter()
            s = train(cfg, progress=False)
            wall = time.perf_counter() - t0
            line = (
                f"{algo:<6} train {wall:6.1f} s ({s.demos} demos, {s.samples} samples, "
                f"{s.gradient_steps} gradient steps"
            )
            if s.env_steps:
                ratio = s.env_steps_per_second / raw
                line += (
                    f", {s.env_steps} env steps: {s.env_steps_per_second:.0f} training env "
                    f"steps/s = {ratio:.2f} x raw"
                )
                if s.rollout_success:
                    line += "; rollout success per round " + ", ".join(
                        f"{x:.2f}" for x in s.rollout_success
                    )
            if s.resumed_from >= 0:
                line += f"; resumed after round {s.resumed_from}"
            print(line + ")")
            policy, _ = load_policy(run)
            t0 = time.perf_counter()
            (r,) = evaluate(policy, tests, "test", [c], args.episodes)
            print(f"       test: {r.line()} [{time.perf_counter() - t0:.1f} s]")
            rates.append((c, algo, r.rate))
            for decoding, gdemos in gen_demos.items() if algo in ("bc", "dagger") else ():
                tag = "" if decoding == "greedy" else f"-{decoding}"
                run_g = os.path.join(
                    args.out, "runs", f"{c}-{algo}-generated{tag}{noise.replace('_', '-')}"
                )
                t0 = time.perf_counter()
                sg = train(cfg.replace_demos(gdemos, run_g), progress=False)
                wall = time.perf_counter() - t0
                pol_g, _ = load_policy(run_g)
                (rg,) = evaluate(pol_g, tests, "test", [c], args.episodes)
                ratio = rg.rate / r.rate if r.rate else float("nan")
                print(
                    f"{algo + ' gen ' + decoding:<10} train {wall:6.1f} s ({sg.demos} generated "
                    f"demos, {sg.samples} samples)\n       test: {rg.line()}\n       generated / "
                    f"real = {ratio:.2f} (target >= 0.90)"
                )
                rates.append((c, f"{algo}-gen{tag or '-greedy'}", rg.rate))
    print("\n== summary (test split, unseen instances)")
    for algo in sorted({a for _, a, _ in rates}, key=[a for _, a, _ in rates].index):
        got = [x for c, a, x in rates if a == algo]
        print(
            f"{algo:<6} " + "  ".join(f"{c} {x:.3f}" for c, a, x in rates if a == algo)
            + f"  | mean over {len(got)} categories {np.mean(got):.3f}"
        )  # fmt: skip


if __name__ == "__main__":
    main()
