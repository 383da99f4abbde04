"""The manipulation language model against its baselines, on held-out instances, in one run.

    python benchmarks/bench_lm.py --run RUN --data DIR [--per-category 20] [--physics 10]

Prints (and writes as JSON with ``--json FILE``):

1. speed: training throughput (target ids/s, fresh model of the run's configuration, batch 32),
   the time to generate one sequence with and without the key-value cache (target: under 1 s
   with it), sequences/s batched (16) against one at a time, peak memory;
2. prediction and interpolation on the test split (instances never trained on): ADE/FDE of hand
   keypoints and of the wrist (mm, at the model's keyframes) for the model (sampled, and greedy;
   each also with <g> kept among the known frames', :func:`policies.lm.constraint.known_grasp`)
   against holding the last known frame, filling the gap linearly (interpolation), and
   retrieving the training sequence of the same category with the nearest instruction (plain,
   and moved to continue from the known frames); the model must beat the best baseline by 20%;
   propose's default (<g> kept, the generated keyframes joined to the real known ones,
   :mod:`policies.lm.join_known`) has rows of its own;
3. physics: the share of generated sequences (generation task, from each test sequence's
   instruction and start state) whose joint reaches the instructed target when replayed with
   the object moved only through contact, against the real test sequences' share (target: at
   least 90% of it), per category (one sample's rate: the mean of ``--physics-draws`` draws
   per case, default 4, since one draw swings by several cases from seed to seed); with the
   stated amount kept at decoding
   (:mod:`policies.lm.amount_constraint`), the grasp within reach of the part
   (:mod:`policies.lm.reach_constraint`), the wrist carried with the part
   (:mod:`policies.lm.follow_part`), the grasp brought onto it
   (:mod:`policies.lm.contact_closure`), the fingers held at the grasp
   (:mod:`policies.lm.finger_hold`) and the motion ended on the stated amount
   (:func:`policies.lm.amount_constraint.stated_end`), and with each left free;
4. the token policy's episodes in the registered MANO-like environments (test instances);
5. does the motion do what the words say: on test objects, instructions whose direction, amount
   and side are varied while the rest stays: the joint moves the instructed way, ends within
   5 degrees / 1 cm of the instructed amount, the hand holds the named side (with the side and
   amount rules of decoding, and with each left free); and, on the test sequences' own
   instructions, the hand holds the grasp region they name and faces the way they name (with
   the rules, with the side and region or the orientation free, and the real sequence's own
   grasp);
6. paper scale: the time of one epoch of the default backbone on this build, and one step of the
   Hugging Face path with a tiny Llama.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import resource
import time

import numpy as np
import torch

from haoi_envs.constants import CATEGORIES
from haoi_envs.data.schema import HAND_POSE, HAND_ROT, HAND_TRANS, motion_start
from haoi_envs.demo_stages import DemoRequest
from policies.lm.batches import BatchMaker, batch_sequences
from policies.lm.checkpoint import tokenizer_checksum
from policies.lm.constraint import ColumnMask, known_grasp
from policies.lm.corpus import load_corpus
from policies.lm.demo_stage import DEMO_SAMPLING, RERANK, first_passing
from policies.lm.evaluation import (
    InstructionRetrieval,
    aligned,
    displacement_errors,
    grasp_side,
    hold_last,
    linear_gap,
    mean_displacement,
    wilson_interval,
)
from policies.lm.generate import SamplingConfig, generate
from policies.lm.join_known import KnownFrames
from policies.lm.physics_check import physics_check
from policies.lm.policy import TokenPolicy
from policies.lm.prompts import eval_prompt, eval_split, known_frames
from policies.lm.sequences import keyframe_indices
from policies.lm.trainer import CORPUS_DIR, Objective, build_model


def pick(corpus, per_category: int, seed: int = 0) -> np.ndarray:
    """Up to ``per_category`` corpus indices of each category, drawn with a seed."""
    rng = np.random.default_rng(seed)
    cats = np.asarray(corpus.category)
    out = []
    for c in CATEGORIES:
        idx = np.flatnonzero(cats == c)
        if len(idx):
            out.extend(rng.choice(idx, min(per_category, len(idx)), replace=False).tolist())
    return np.asarray(sorted(out))


# ---------------------------------------------------------------------------- speed
def bench_speed(policy, train, config, tokenizer) -> dict:
    maker = BatchMaker(train, config, policy.encoder)
    torch.manual_seed(0)
    model = build_model(config)
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-4)
    objective = Objective(config, tokenizer, train)
    model.train()
    ids, secs = 0, 0.0
    for step in range(6):
        b = maker.make(batch_sequences(step, len(train), 32, 0), np.random.default_rng(step))
        t0 = time.perf_counter()
        loss, _ = objective(model, b, b.num_targets, step)
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step:  # the first step warms up
            secs += time.perf_counter() - t0
            ids += b.num_targets
    out = {"train_ids_per_s": ids / secs, "train_step_s": secs / 5}
    # Generation of one sequence (generation task), with and without the cache.
    i = 0
    cond = maker.cond(np.array([i]), [train.instruction[i]])
    prompt = eval_prompt("generation", train.sequence_tokens(i), policy.model.vocab, config)
    for use_cache in (True, False):
        s = SamplingConfig(use_cache=use_cache)
        generate(policy.model, cond, [prompt], s, seed=0)
        t0 = time.perf_counter()
        reps = 3
        for r in range(reps):
            seq = generate(policy.model, cond, [prompt], s, seed=r)[0]
        out[f"generate_one_s_{'cache' if use_cache else 'nocache'}"] = (
            time.perf_counter() - t0
        ) / reps
        out["generated_keyframes"] = len(seq)
    n = 16
    idx = np.arange(n) % len(train)
    cond16 = maker.cond(idx, [train.instruction[k] for k in idx])
    prompts = [
        eval_prompt("generation", train.sequence_tokens(int(k)), policy.model.vocab, config)
        for k in idx
    ]
    t0 = time.perf_counter()
    generate(policy.model, cond16, prompts, SamplingConfig(), seed=0)
    out["batched_sequences_per_s"] = n / (time.perf_counter() - t0)
    out["one_at_a_time_sequences_per_s"] = 1.0 / out["generate_one_s_cache"]
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    out["params"] = sum(p.numel() for p in model.parameters())
    return out


# ---------------------------------------------------------------------------- ADE / FDE
def decode_keypoints(policy, tokens: torch.Tensor, obj, joint: int, shape) -> np.ndarray:
    dec = policy.tokenizer.decode(tokens, obj, shape=torch.as_tensor(shape), joint=joint)
    return dec.keypoints.numpy()


def bench_completion(policy, train, test, seqs: np.ndarray, encoder) -> dict:
    config = policy.config
    maker = BatchMaker(test, config, encoder)
    retrieval = InstructionRetrieval(train, encoder)
    objects = {}
    from haoi_envs.objects import make_object

    def obj_of(i):
        key = test.object_keys[int(test.object_id[i])]
        if key not in objects:
            objects[key] = make_object(key[0], key[1], variant=key[2] or None)
        return objects[key]

    from haoi_envs.data import HaoiLangDataset

    ds = HaoiLangDataset(os.environ["HAOI_BENCH_DATA"], split="test")
    results: dict = {}
    for task in ("prediction", "interpolation"):
        rows: dict[str, list] = {}
        per_cat: dict[str, dict[str, list]] = {}
        groups: dict[int, list[int]] = {}
        for i in seqs:
            groups.setdefault(int(test.lengths[i]), []).append(int(i))
        for K, members in groups.items():
            known, (a, b) = eval_split(task, K, config)
            frames = np.arange(known, K) if task == "prediction" else np.arange(a, b)
            idx = np.asarray(members)
            cond = maker.cond(idx, [test.instruction[i] for i in idx])
            prompts = [
                eval_prompt(task, test.sequence_tokens(i), policy.model.vocab, config) for i in idx
            ]
            kept = torch.as_tensor(known_frames(task, K, config))
            masks = [known_grasp(policy.model.vocab, test.sequence_tokens(i), kept) for i in idx]
            rule = (
                []
                if masks[0] is None
                else [ColumnMask(0, config.columns, torch.stack([m.mask for m in masks]))]
            )
            greedy = SamplingConfig(temperature=0.0)
            outs = {
                "model (sampled)": generate(policy.model, cond, prompts, SamplingConfig(), seed=0),
                "model (greedy)": generate(policy.model, cond, prompts, greedy, seed=0),
                "model (sampled, <g> of the known frames)": generate(
                    policy.model, cond, prompts, SamplingConfig(), seed=0, constraints=rule
                ),
                "model (greedy, <g> of the known frames)": generate(
                    policy.model, cond, prompts, greedy, seed=0, constraints=rule
                ),
            }
            for k, i in enumerate(idx):
                real = test.keypoints[i, :K]
                obj, j = obj_of(i), int(test.joint[i])
                cat = test.category[i]
                preds = {}
                item = ds.raw(int(test.index[i]))
                kf = keyframe_indices(len(item[HAND_TRANS]), config.frame_stride, config.max_frames)
                given = np.ones(K, dtype=bool)
                given[frames] = False
                real_hand = KnownFrames(
                    *(item[key][kf] for key in (HAND_ROT, HAND_POSE, HAND_TRANS)),
                    given,
                    item["object_q"][kf, j],
                )
                for name, o in outs.items():
                    full = test.sequence_tokens(i).clone()
                    full[torch.as_tensor(frames)] = o[k][: len(frames)]
                    preds[name] = decode_keypoints(policy, full, obj, j, test.shape[i])[frames]
                    if "known frames" in name:  # propose's default: joined to the known frames
                        seq = policy.to_sequence(
                            full,
                            obj,
                            j,
                            motion_start(item),
                            test.instruction[i],
                            task,
                            test.shape[i],
                            known=real_hand,
                        )
                        at = seq.arrays["keyframes"][frames]
                        preds[name.replace(")", ", joined to them)")] = seq.arrays["keypoints"][at]
                if task == "prediction":
                    preds["hold last frame"] = hold_last(real, known - 1, frames)
                else:
                    preds["hold last frame"] = hold_last(real, a - 1, frames)
                    preds["linear fill"] = linear_gap(real, a, b)
                r = retrieval.nearest(test.instruction[i], cat)
                rk = retrieval.keypoints(r, K)
                preds["retrieval"] = rk[frames]
                anchors = [known - 1] if task == "prediction" else [a - 1, b]
                preds["retrieval, aligned"] = aligned(rk, real, anchors, frames)
                for name, p in preds.items():
                    e = displacement_errors(p, real[frames])
                    rows.setdefault(name, []).append(e)
                    per_cat.setdefault(cat, {}).setdefault(name, []).append(e.ade)
        results[task] = {
            "rows": {n: vars(mean_displacement(r)) for n, r in rows.items()},
            "per_category_ade": {
                c: {n: float(np.mean(v)) for n, v in d.items()} for c, d in per_cat.items()
            },
            "sequences": len(seqs),
        }
    return results


# ---------------------------------------------------------------------------- physics
GREEDY = SamplingConfig(temperature=0.0)
PHYSICS_ROWS: tuple[tuple[str, str, SamplingConfig, bool, dict], ...] = (
    # (key, column, sampling, reranked, propose's switches)
    ("generated", "generated", SamplingConfig(), False, {}),
    ("greedy", "greedy", GREEDY, False, {}),
    ("reranked", "best of {rerank}", SamplingConfig(), True, {}),
    (
        "generated_follow_free",
        "generated, wrist as decoded",
        SamplingConfig(),
        False,
        {"follow": False},
    ),
    ("greedy_follow_free", "greedy, wrist as decoded", GREEDY, False, {"follow": False}),
    (
        "generated_amount_free",
        "generated, amount free",
        SamplingConfig(),
        False,
        {"keep_amount": False},
    ),
    (
        "generated_reach_free",
        "generated, reach free",
        SamplingConfig(),
        False,
        {"keep_reach": False},
    ),
    (
        "generated_push_free",
        "generated, pushing side free",
        SamplingConfig(),
        False,
        {"keep_push": False},
    ),
    (
        "generated_orientation_free",
        "generated, orientation free",
        SamplingConfig(),
        False,
        {"keep_orientation": False},
    ),
    (
        "generated_touch_free",
        "generated, grasp as decoded (no touch)",
        SamplingConfig(),
        False,
        {"keep_touch": False},
    ),
    (
        "generated_fingers_free",
        "generated, fingers as decoded",
        SamplingConfig(),
        False,
        {"keep_fingers": False},
    ),
    (
        "generated_end_free",
        "generated, end as decoded",
        SamplingConfig(),
        False,
        {"keep_end": False},
    ),
)
"""The physics table's proposal rows: the default decoding, and each rule left out."""


DRAW_SEED_STRIDE = 1000
"""The physics check's extra draws of a case's one sample use seeds ``i + k * stride``."""


def bench_physics(
    policy, test, seqs: np.ndarray, rerank: int = 8, draws: int = 4, quick: bool = False
) -> dict:
    """Physics success per category (counts of each row's successes, ``n`` cases; ``cases``:
    each case's test index and whether each row passed).

    The default decoding's one sample (``"generated"``, seed ``i`` for case ``i``) is drawn
    ``draws`` times in all (the others, ``"draw1"``, ... with seeds ``i + k``
    :data:`DRAW_SEED_STRIDE`): one draw per case swings by several cases of 70 from seed to
    seed, so the rate of one sample is the mean over the draws. ``quick``: those draws and the
    real sequence only (no other row, no demo stage, no real tokens; about 8 of 58 minutes)."""
    import gymnasium as gym

    from haoi_envs.data import HaoiLangDataset
    from haoi_envs.envs.registration import env_id

    ds = HaoiLangDataset(os.environ["HAOI_BENCH_DATA"], split="test")
    out: dict[str, dict] = {}
    envs: dict = {}
    for i in seqs:
        item = ds.raw(int(test.index[i]))
        key = (item["category"], int(item["instance"]), item["variant"] or None)
        if key not in envs:
            envs[key] = gym.make(env_id(key[0], "MANO"), instance=key[1], variant=key[2]).unwrapped
            envs[key].reset(seed=0)
        env = envs[key]
        j = int(item["joint"])
        target = float(item["goal"][j])
        q0 = motion_start(item)  # the state the instruction describes the motion from
        checks = {}
        for name, _, sampling, reranked, switches in PHYSICS_ROWS[:1] if quick else PHYSICS_ROWS:
            seq = policy.propose(
                item["instruction"],
                env.obj,
                "generation",
                n=1,
                seed=int(i),
                joint=j,
                q_start=q0,
                sampling=sampling,
                rerank=rerank if reranked else 1,
                **switches,
            )[0]
            checks[name] = physics_check(seq.as_dict(), *key, target=target, env=env)
        for k in range(1, draws):
            seq = policy.propose(
                item["instruction"], env.obj, "generation", n=1,
                seed=int(i) + k * DRAW_SEED_STRIDE, joint=j, q_start=q0,
            )[0]  # fmt: skip
            checks[f"draw{k}"] = physics_check(seq.as_dict(), *key, target=target, env=env)
        checks["real"] = physics_check(item, *key, target=target, env=env)
        if quick:
            _count_case(out, key[0], int(i), checks)
            continue
        # The main job's stage (haoi demo): proposals sampled and reranked as it does, the
        # first that passes the physics check kept; a success when one passes.
        pool = policy.propose(
            item["instruction"],
            env.obj,
            n=DemoRequest.proposals,
            seed=int(i),
            joint=j,
            q_start=q0,
            sampling=SamplingConfig(*DEMO_SAMPLING),
            rerank=RERANK,
        )
        k, verified = first_passing(pool, env.obj, target, env)
        checks["verified"] = verified[k]
        # The ceiling of any token model: the real sequence's own keyframe tokens, decoded
        # (wrist as decoded, and carried with the part as generated motions are, without the
        # touch, the finger hold or the end on the amount: the tokens' own grasp and motion).
        for name, carry in (("tokenised", None), ("tokenised_follow", 0)):
            own = policy.to_sequence(
                test.sequence_tokens(int(i)),
                env.obj,
                j,
                q0,
                item["instruction"],
                "tokens",
                follow_from=carry,
            )
            checks[name] = physics_check(own.as_dict(), *key, target=target, env=env)
        _count_case(out, key[0], int(i), checks)
    for env in envs.values():
        env.close()
    return out


def _count_case(out: dict, category: str, index: int, checks: dict) -> None:
    """Adds one case's physics checks to its category's counts."""
    row = out.setdefault(category, {name: 0 for name in (*checks, "right_way", "n")})
    for name, c in checks.items():
        row[name] += int(c.success)
    row["right_way"] += int(checks["generated"].moved_right_way)
    row["n"] += 1
    # Each case's outcomes, so two runs compare case by case (a paired sign test).
    row.setdefault("cases", []).append(
        {"index": index, **{name: bool(c.success) for name, c in checks.items()}}
    )


def print_physics(phy: dict, rerank: int) -> None:
    """The physics table: real, through the tokens, the default decoding (one draw, and the mean
    of the draws), each rule left out."""
    if not phy:
        print("no physics cases")
        return
    first = next(iter(phy.values()))
    cols = [(k, c.format(rerank=rerank)) for k, c, *_ in PHYSICS_ROWS if k in first]
    draws = 1 + sum(1 for k in first if re.fullmatch(r"draw\d+", k))
    names = {
        "real": "real",
        "tokenised": "real, through the tokens",
        "tokenised_follow": "real, through the tokens, wrist carried",
        "generated": "generated",
    }
    keys = [k for k in names if k in first]
    rest = [k for k, _ in cols if k != "generated"] + (["verified"] if "verified" in first else [])
    head = [
        *[names[k] for k in keys],
        "95% interval",
        "moved the right way",
        "generated / real",
        f"generated, mean of {draws} draws (of real)",
        *[c for k, c in cols if k != "generated"],
        *(
            [f"haoi demo's stage (first of {DemoRequest.proposals} that passes)"]
            if "verified" in first
            else []
        ),
    ]
    print("| category | " + " | ".join(head) + " |")
    print("|---" * (len(head) + 1) + "|")
    extra = [f"draw{k}" for k in range(1, draws)]
    total = {k: sum(r[k] for r in phy.values()) for k in (*keys, *rest, *extra, "right_way", "n")}
    for c, r in [*phy.items(), ("all", total)]:
        n = r["n"]
        lo, hi = wilson_interval(r["generated"], n)
        ratio = r["generated"] / r["real"] if r["real"] else float("nan")
        cells = [f"{r[k]}/{n}" for k in keys]
        cells += [f"{lo:.2f}-{hi:.2f}", f"{r['right_way']}/{n}", f"{ratio:.2f}"]
        mean = (r["generated"] + sum(r[k] for k in extra)) / draws
        cells.append(f"{mean:.1f}/{n} ({mean / r['real']:.2f})" if r["real"] else f"{mean:.1f}")
        if c == "all":
            cells[-2] += " (one draw)"
            cells[-1] += " (target >= 0.90)"
        for k in rest:
            of_real = f" ({r[k] / max(r['real'], 1):.2f} of real)" if c == "all" else ""
            cells.append(f"{r[k]}/{n}{of_real}")
        print(f"| {c} | " + " | ".join(cells) + " |")


# ---------------------------------------------------------------------------- environments
def bench_env(policy, test, episodes: int) -> dict:
    """Token-policy episodes in the registered MANO-like environments on test instances."""
    import gymnasium as gym

    from haoi_envs.envs.registration import env_id

    out = {}
    for c in CATEGORIES:
        keys = sorted({k for k in test.object_keys if k[0] == c})
        if not keys:
            continue
        ok = 0
        for e in range(episodes):
            cat, inst, variant = keys[e % len(keys)]
            env = gym.make(env_id(cat, "MANO"), instance=inst, variant=variant or None)
            ok += int(policy.run_episode(env, seed=e)["success"])
            env.close()
        out[c] = {"success": ok, "n": episodes}
    return out


# ---------------------------------------------------------------------------- region
def bench_region(policy, test, seqs: np.ndarray) -> dict:
    """How often the hand holds the grasp region the instruction names, and faces the way it
    names, per category: one generated sample per test sequence (seed i, the default rules;
    with the side, region and orientation free (``keep_side=False``); with the orientation
    alone free), and the real sequence's own grasp
    read the same way (:func:`policies.lm.region_constraint.hand_regions`,
    :func:`policies.lm.orientation_constraint.orientation_held`; first frame)."""
    from haoi_envs.data import HaoiLangDataset
    from haoi_envs.objects import make_object
    from policies.lm.orientation_constraint import named_orientation, orientation_held
    from policies.lm.region_constraint import hand_regions, named_region

    ds = HaoiLangDataset(os.environ["HAOI_BENCH_DATA"], split="test")
    out: dict[str, dict] = {}
    keys = ("generated", "free", "real", "named")
    for i in seqs:
        item = ds.raw(int(test.index[i]))
        c = str(item["category"])
        obj = make_object(c, int(item["instance"]), variant=str(item["variant"]) or None)
        j, q0 = int(item["joint"]), motion_start(item)
        text = str(item["instruction"])
        label = named_region(text, obj, obj.joints[j].part)
        facing = named_orientation(text)
        row = out.setdefault(c, {"n": 0, **dict.fromkeys(keys, 0), **dict.fromkeys(
            [f"o_{k}" for k in keys], 0)})  # fmt: skip
        row["n"] += 1
        runs: dict[str, dict] = {}
        if label is not None or facing.named:
            runs["generated"] = {}
        if label is not None:
            runs["free"] = {"keep_side": False}
        if facing.named:
            runs["o_free"] = {"keep_orientation": False}
        got = {
            key: policy.propose(text, obj, n=1, seed=int(i), joint=j, q_start=q0, **kw)[0].arrays
            for key, kw in runs.items()
        }
        if label is not None:
            row["named"] += 1
            real = np.asarray(item["keypoints"])[:1]
            q_real = np.asarray(item["object_q"])[0]
            row["real"] += int(hand_regions(real, obj, j, q_real)[0] == label)
            for key in ("generated", "free"):
                kp = np.asarray(got[key]["keypoints"])[:1]
                q = np.asarray(got[key]["object_q"])[0]
                row[key] += int(hand_regions(kp, obj, j, q)[0] == label)
        if facing.named:
            row["o_named"] += 1
            row["o_real"] += int(orientation_held(np.asarray(item["hand_rot"])[:1], facing)[0])
            for key, src in (("o_generated", "generated"), ("o_free", "o_free")):
                rot = np.asarray(got[src]["hand_rot"])[:1]
                row[key] += int(orientation_held(rot, facing)[0])
    return out


# ---------------------------------------------------------------------------- words
_NUM = re.compile(r"(\d+(?:\.\d+)?)\s*(degrees|centimetres)")


def bench_words(policy, test, seqs: np.ndarray, rerank: int = 8) -> dict:
    """Direction, amount and side of generated motions under varied instructions: greedy plans,
    and the best of ``rerank`` samples by instruction consistency (``propose(rerank=...)``)."""
    greedy = SamplingConfig(temperature=0.0)
    return {
        "greedy": _words(policy, test, seqs, greedy, 1),
        f"best of {rerank}": _words(policy, test, seqs, SamplingConfig(), rerank),
        "greedy, grasp side free (keep_side=False)": _words(
            policy, test, seqs, greedy, 1, keep_side=False
        ),
        "greedy, joint amount free (keep_amount=False)": _words(
            policy, test, seqs, greedy, 1, keep_amount=False
        ),
    }


def _words(
    policy,
    test,
    seqs: np.ndarray,
    sampling,
    rerank: int,
    keep_side: bool = True,
    keep_amount: bool = True,
) -> dict:
    from haoi_envs.data.captions import LOCATION_PHRASES
    from haoi_envs.envs.manipulation_task import instruction as task_sentence
    from haoi_envs.objects import make_object
    from policies.lm.instruction import parse_instruction
    from policies.lm.region_constraint import named_region, region_locations

    stats = {
        "direction": [0, 0],
        "amount": [0, 0],
        "side": [0, 0],
        "side_real": [0, 0],
        "side_consistent": [0, 0],
        "side_contradicting": [0, 0],
    }
    amount_err = []
    for n_case, i in enumerate(seqs):
        key = test.object_keys[int(test.object_id[i])]
        obj = make_object(key[0], key[1], variant=key[2] or None)
        j = int(test.joint[i])
        lo, hi = float(test.lo[i]), float(test.hi[i])
        spec = obj.joints[j]
        tol = math.radians(5.0) if spec.type == "revolute" else 0.01  # the bounds
        # Direction and amount: targets a quarter and three quarters up the range, from each
        # end, in the environments' task sentence.
        for kind, start, frac in (
            ("open", lo, 0.35),
            ("open", lo, 0.75),
            ("close", hi, 0.25),
            ("close", hi, 0.6),
        ):
            target = lo + frac * (hi - lo)
            q0 = np.asarray(obj.joint_ranges)[:, 0].copy()
            q0[j] = start
            text = task_sentence(obj, kind, j, target, lo)
            # The end as its last <j> decodes: with ``keep_end`` (propose's default) a motion
            # the amount rule brings near the target ends on it, true by construction.
            seq = policy.propose(
                text, obj, n=1, seed=n_case, joint=j, q_start=q0, sampling=sampling,
                rerank=rerank, keep_side=keep_side, keep_amount=keep_amount, keep_end=False,
            )[0]  # fmt: skip
            end = float(seq.arrays["object_q"][-1, j])
            stats["direction"][0] += int((end - start) * (target - start) > 0)
            stats["direction"][1] += 1
            stats["amount"][0] += int(abs(end - target) <= tol)
            stats["amount"][1] += 1
            amount_err.append(
                abs(end - target) / (math.radians(1) if spec.type == "revolute" else 0.01)
            )
        # Side: the test instruction with its side named, and with its location phrase swapped
        # for the other side's (palm and finger directions stay as they were).
        text = test.instruction[i]
        named = parse_instruction(text).side
        if named not in ("left", "right"):
            continue
        other = "right" if named == "left" else "left"
        phrase = next((k, p) for k, p in enumerate(LOCATION_PHRASES[named]) if p in text)
        swapped = text.replace(phrase[1], LOCATION_PHRASES[other][phrase[0]])
        q0 = np.asarray(obj.joint_ranges)[:, 0].copy()
        q0[j] = float(test.start[i])
        real = test.keypoints[i, : int(test.lengths[i])]
        stats["side_real"][0] += int(grasp_side(real, obj, spec.part, q0) == named)
        stats["side_real"][1] += 1
        for side, t in ((named, text), (other, swapped)):
            seq = policy.propose(
                t, obj, n=1, seed=n_case, joint=j, q_start=q0, sampling=sampling,
                rerank=rerank, keep_side=keep_side, keep_amount=keep_amount,
            )[0]  # fmt: skip
            got = grasp_side(seq.arrays["keypoints"], obj, spec.part, q0)
            stats["side"][0] += int(got == side)
            stats["side"][1] += 1
            # Words that name a region lying only off this side contradict themselves (the
            # swap of "the handle near the left end" of a door whose handle is on its left).
            region = named_region(t, obj, spec.part)
            agree = region is None or side in region_locations(obj, spec.part, region, q0)
            row = stats["side_consistent" if agree else "side_contradicting"]
            row[0] += int(got == side)
            row[1] += 1
    out = {k: {"ok": v[0], "n": v[1], "rate": v[0] / max(v[1], 1)} for k, v in stats.items()}
    out["amount"]["median_error_deg_or_cm"] = float(np.median(amount_err)) if amount_err else 0.0
    return out


# ---------------------------------------------------------------------------- paper scale
def bench_scale(speed: dict, train, config) -> dict:
    from policies.lm.hf_backbone import HFManipulationLM, tiny_llama
    from policies.lm.model import Conditioning

    out = {
        "epoch_s_default": speed["train_step_s"] * len(train) / 32,
        "train_sequences": len(train),
    }
    hf = HFManipulationLM(config, stage="instruct", model=tiny_llama())
    B, L = 8, 60
    c = config
    cond = Conditioning(
        torch.randn(B, c.object_points, 5),
        torch.randn(B, 17),
        torch.randn(B, 15),
        torch.randn(B, 30, c.text_dim),
        torch.ones(B, 30, dtype=torch.bool),
    )
    ids = torch.randint(5, hf.vocab.size, (B, L))
    tg = ids.clone()
    tg[:, :4] = -100
    rows = hf.columns_of(ids) - 1
    rows = torch.where(rows < 0, torch.zeros_like(rows), rows)
    opt = torch.optim.AdamW([p for p in hf.parameters() if p.requires_grad], lr=1e-4)
    times = []
    for _ in range(4):
        t0 = time.perf_counter()
        _, loss = hf(cond, ids, torch.zeros_like(ids), tg.roll(-1, 1), rows.roll(-1, 1))
        opt.zero_grad()
        loss.total.backward()
        opt.step()
        times.append(time.perf_counter() - t0)
    out["hf_tiny_llama_step_s"] = float(np.mean(times[1:]))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--run", required=True)
    p.add_argument("--data", required=True)
    p.add_argument(
        "--per-category",
        type=int,
        default=20,
        help="test sequences per category for prediction and interpolation",
    )
    p.add_argument(
        "--physics", type=int, default=10, help="test sequences per category for the physics check"
    )
    p.add_argument(
        "--words",
        type=int,
        default=3,
        help="test sequences per category for the instruction variations",
    )
    p.add_argument(
        "--skip",
        nargs="*",
        default=[],
        choices=["speed", "completion", "physics", "env", "words", "region", "scale"],
    )
    p.add_argument(
        "--region",
        type=int,
        default=15,
        help="test sequences per category for the named grasp region and orientation",
    )
    p.add_argument(
        "--episodes",
        type=int,
        default=6,
        help="token-policy episodes per category in the MANO-like environments",
    )
    p.add_argument(
        "--rerank",
        type=int,
        default=8,
        help="samples per proposal of the reranked rows (physics, words)",
    )
    p.add_argument(
        "--physics-quick",
        action="store_true",
        help="physics: only the default decoding's draws and the real sequences (8 of 58 min)",
    )
    p.add_argument(
        "--physics-seed",
        type=int,
        default=1,
        help="seed of the physics check's choice of test sequences",
    )
    p.add_argument(
        "--physics-draws",
        type=int,
        default=4,
        help="draws of the one-sample physics row per case (its rate is their mean)",
    )
    p.add_argument("--json", default=None, metavar="FILE")
    args = p.parse_args(argv)
    if args.physics_draws < 1:
        p.error(f"--physics-draws must be at least 1, got {args.physics_draws}")
    os.environ["HAOI_BENCH_DATA"] = args.data
    policy = TokenPolicy.load(args.run)
    config, tok = policy.config, policy.tokenizer
    _, sha = tokenizer_checksum(os.path.join(args.run, "tokenizer"))
    cache = os.path.join(args.run, CORPUS_DIR)
    train = load_corpus(args.data, "train", tok, sha, config, cache, progress=True)
    test = load_corpus(args.data, "test", tok, sha, config, cache, progress=True)
    report: dict = {"run": os.path.abspath(args.run), "test_sequences": len(test)}
    if "speed" not in args.skip:
        report["speed"] = s = bench_speed(policy, train, config, tok)
        print(f"\n## Speed (2 CPU threads: {torch.get_num_threads()})")
        print(
            f"training: {s['train_ids_per_s']:.0f} target ids/s ({s['train_step_s']:.2f} s per "
            f"step of 32 sequences), {s['params'] / 1e6:.2f} M parameters"
        )
        r = s["generate_one_s_nocache"] / s["generate_one_s_cache"]
        print(
            f"one sequence ({s['generated_keyframes']} keyframes = "
            f"{(s['generated_keyframes'] - 1) * config.frame_stride + 1} frames): "
            f"{s['generate_one_s_cache']:.3f} s with the cache, "
            f"{s['generate_one_s_nocache']:.3f} s without: {r:.1f}x (target < 1 s: "
            f"{'met' if s['generate_one_s_cache'] < 1 else 'MISSED'})"
        )
        print(
            f"batched (16): {s['batched_sequences_per_s']:.1f} sequences/s against "
            f"{s['one_at_a_time_sequences_per_s']:.1f} one at a time: "
            f"{s['batched_sequences_per_s'] / s['one_at_a_time_sequences_per_s']:.1f}x"
        )
        print(f"peak memory: {s['peak_rss_mb']:.0f} MB resident")
    if "completion" not in args.skip:
        seqs = pick(test, args.per_category)
        report["completion"] = comp = bench_completion(policy, train, test, seqs, policy.encoder)
        for task, res in comp.items():
            print(f"\n## {task} on {res['sequences']} held-out sequences (mm, at keyframes)")
            print("| method | ADE | FDE | wrist ADE | wrist FDE |\n|---|---|---|---|---|")
            for name, r in res["rows"].items():
                print(
                    f"| {name} | {r['ade']:.1f} | {r['fde']:.1f} | {r['wrist_ade']:.1f} | "
                    f"{r['wrist_fde']:.1f} |"
                )
            base = min(v["ade"] for k, v in res["rows"].items() if not k.startswith("model"))
            basef = min(v["fde"] for k, v in res["rows"].items() if not k.startswith("model"))
            for label in (
                "sampled",
                "greedy",
                "sampled, <g> of the known frames",
                "greedy, <g> of the known frames",
                "sampled, <g> of the known frames, joined to them",
                "greedy, <g> of the known frames, joined to them",
            ):
                row = res["rows"][f"model ({label})"]
                print(
                    f"model ({label}) / best baseline: ADE {row['ade'] / base:.2f}, FDE "
                    f"{row['fde'] / basef:.2f} (target <= 0.80: "
                    f"{'met' if max(row['ade'] / base, row['fde'] / basef) <= 0.8 else 'MISSED'})"
                )
    if "physics" not in args.skip:
        seqs = pick(test, args.physics, seed=args.physics_seed)
        report["physics"] = phy = bench_physics(
            policy, test, seqs, args.rerank, args.physics_draws, args.physics_quick
        )
        print("\n## Physics: joint reaches the instructed target, object moved only by contact")
        print_physics(phy, args.rerank)
    if "env" not in args.skip:
        report["env"] = ev = bench_env(policy, test, args.episodes)
        print(
            "\n## Token policy in haoi_envs/<Category>-MANO-v0 (test instances, env task sentence)"
        )
        print("| category | success | 95% interval |\n|---|---|---|")
        for c, r in ev.items():
            lo, hi = wilson_interval(r["success"], r["n"])
            print(f"| {c} | {r['success']}/{r['n']} | {lo:.2f}-{hi:.2f} |")
    if "words" not in args.skip:
        seqs = pick(test, args.words, seed=2)
        report["words"] = ws = bench_words(policy, test, seqs, args.rerank)
        print("\n## Does the motion do what the words say (decoded joint, fingertip side)")
        for mode, w in ws.items():
            print(f"{mode}:")
            print(
                f"  direction right: {w['direction']['ok']}/{w['direction']['n']} "
                f"({w['direction']['rate']:.2f}; target 0.95)"
            )
            print(
                f"  within 5 deg / 1 cm of the amount: {w['amount']['ok']}/{w['amount']['n']} "
                f"({w['amount']['rate']:.2f}; target 0.80), median error "
                f"{w['amount']['median_error_deg_or_cm']:.1f} deg or cm"
            )
            print(
                f"  named side held: {w['side']['ok']}/{w['side']['n']} "
                f"({w['side']['rate']:.2f}; target 0.90); the measure agrees with the real "
                f"sequences' instructions in {w['side_real']['ok']}/{w['side_real']['n']}"
            )
            a, c = w["side_consistent"], w["side_contradicting"]
            print(
                f"    of which words whose named region lies on the side: {a['ok']}/{a['n']}; "
                f"whose named region lies only off it (no hand holds both): {c['ok']}/{c['n']}"
            )
    if "region" not in args.skip:
        seqs = pick(test, args.region, seed=3)
        report["region"] = rg = bench_region(policy, test, seqs)
        print("\n## The named grasp region held (first frame, one sample per test sequence)")
        print("| category | names a region | generated | side and region free | real |")
        print("|---|---|---|---|---|")
        tot = {k: sum(r[k] for r in rg.values()) for k in ("generated", "free", "real", "named")}
        for c, r in [*rg.items(), ("all", tot)]:
            m = r["named"]
            print(f"| {c} | {m} | {r['generated']}/{m} | {r['free']}/{m} | {r['real']}/{m} |")
        print("\n## The named palm and finger directions held (first frame, the same samples)")
        print("| category | names them | generated | orientation free | real |")
        print("|---|---|---|---|---|")
        keys = ("o_generated", "o_free", "o_real", "o_named")
        tot = {k: sum(r[k] for r in rg.values()) for k in keys}
        for c, r in [*rg.items(), ("all", tot)]:
            m = r["o_named"]
            print(f"| {c} | {m} | {r['o_generated']}/{m} | {r['o_free']}/{m} | {r['o_real']}/{m} |")
    if "scale" not in args.skip and "speed" in report:
        report["scale"] = sc = bench_scale(report["speed"], train, config)
        print(
            f"\n## Paper scale\none epoch of the default backbone on {sc['train_sequences']} "
            f"training sequences: {sc['epoch_s_default'] / 60:.1f} min on this CPU; the HF "
            f"path (tiny Llama, LoRA, batch 8 x 60 ids): {sc['hf_tiny_llama_step_s']:.3f} s "
            "per step"
        )
    if args.json:
        from haoi_envs.data.shard import atomic_write_json

        atomic_write_json(args.json, report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
