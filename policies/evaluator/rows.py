"""The rows of the evaluation tables: each turns the test motions' prompts into motions.

A row is a callable ``(task, motions, seed) -> Completion``: the motions carry the real test
sequences (their instructions, objects and hand shapes, and their frames, of which a task shows
the model only the known part); the completion holds the row's full motions (known frames kept
as they were) and, for token models, the tokens they were decoded from (for CUC).

* :class:`TokenModelRow`: a trained language model (:class:`policies.lm.policy.TokenPolicy`),
  sampled (temperature 1, top-p 0.95; greedy decoding would make MModality zero);
* :class:`RetrievalRow`: the nearest training motion by instruction, moved to continue from
  the known frames in prediction and interpolation;
* :class:`RegressorRow`: the continuous regressor (generation only);
* :class:`HoldRow` and :class:`LinearRow`: the last known frame held; the gap filled linearly.

Which frames a task scores (:func:`scored_frames`) follows :func:`policies.lm.prompts.eval_split`:
all frames for generation, the last 80% for prediction, the 40-50% gap for interpolation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from policies.evaluator.errors import EvaluatorInputError
from policies.evaluator.motions import MotionSet, motion_object, resample
from policies.lm.config import LMConfig

GEN_CHUNK = 256
"""Prompts per batched generation call."""


@dataclass(frozen=True)
class Completion:
    """A row's motions for one task.

    Attributes:
        motions: the full motions (S, K keyframes), known frames included.
        tokens: (N, columns) int64 every keyframe token row a token model produced (before
            resampling to K), or ``None``.
        codebook_size: entries per codebook of those tokens (0 without tokens).
    """

    motions: MotionSet
    tokens: np.ndarray | None = None
    codebook_size: int = 0


def task_split(task: str, K: int, config: LMConfig) -> tuple[int, tuple[int, int]]:
    """(known prefix frames, (gap start, gap end)) of a task, as the language model's prompts."""
    from policies.lm.prompts import eval_split

    return eval_split(task, K, config)


def scored_frames(task: str, K: int, config: LMConfig) -> np.ndarray:
    """Keyframe indices a task is scored on: all (generation), the predicted 80% (prediction),
    the gap (interpolation)."""
    known, (a, b) = task_split(task, K, config)
    if task == "generation":
        return np.arange(K)
    if task == "prediction":
        return np.arange(known, K)
    return np.arange(a, b)


def _merge_known(task: str, real: MotionSet, gen: MotionSet, config: LMConfig) -> MotionSet:
    """``gen``'s motions with the task's known frames replaced by the real ones."""
    if task == "generation":
        return gen
    K = real.num_frames
    keep = np.setdiff1d(np.arange(K), scored_frames(task, K, config))

    def mix(r, g):
        if r is None or g is None:
            return None
        out = np.array(g, copy=True)
        out[:, keep] = r[:, keep]
        return out

    return real.replace(
        mix(real.keypoints, gen.keypoints),
        mix(real.joint_delta, gen.joint_delta),
        mix(real.rot, gen.rot),
        mix(real.pose, gen.pose),
        mix(real.trans, gen.trans),
    )


class TokenModelRow:
    """A trained language model as a row.

    Args:
        policy: the loaded :class:`~policies.lm.policy.TokenPolicy`.
        corpus: its tokenised test split (:func:`policies.lm.corpus.load_corpus`), in the same
            order as the motions the row is called with (``corpus.index``).
        sampling: how ids are drawn (default: temperature 1, top-p 0.95).
        follow: generation: carry the first keyframe's wrist with the moved part by the decoded
            joint's change, hold its fingers at the grasp and bring the grasp onto the part;
            prediction and interpolation: join the generated keyframes to the real known ones;
            as :meth:`~policies.lm.policy.TokenPolicy.propose` does
            (:mod:`policies.lm.follow_part`, :mod:`policies.lm.finger_hold`,
            :mod:`policies.lm.contact_closure`, :mod:`policies.lm.join_known`), except that
            the joint is left as decoded (``propose`` anchors it to the start state and ends it
            on the stated amount).
        rules: decode under the instruction's rules as
            :meth:`~policies.lm.policy.TokenPolicy.propose` does: generation with the named
            side, the stated amount and the grasp's reach (:mod:`policies.lm.decode_rules`), a
            completion's <g> among its known frames' (:func:`policies.lm.constraint.known_grasp`);
            ``False``: the grammar alone.
        rules_cache: where the rows of one run share the rules they compute per test sequence
            (rows of the same run in other variants); ``None``: a cache of its own.
    """

    def __init__(
        self,
        policy,
        corpus,
        sampling=None,
        follow: bool = True,
        rules: bool = True,
        rules_cache: dict | None = None,
    ):
        from policies.lm.batches import BatchMaker
        from policies.lm.generate import DEFAULT_SAMPLING

        self.policy = policy
        self.corpus = corpus
        self.sampling = sampling or DEFAULT_SAMPLING
        self.follow = follow
        self.rules = rules
        self.rules_cache: dict = {} if rules_cache is None else rules_cache
        self.maker = BatchMaker(corpus, policy.config, policy.encoder)

    def check_aligned(self, motions: MotionSet, name: str) -> None:
        """Refuses a corpus that is not the motions' split in the same order.

        Raises:
            EvaluatorInputError: other sequences or another order.
        """
        c = self.corpus
        ok = len(c) == len(motions) and np.array_equal(c.index, np.arange(len(motions)))
        ok = ok and np.allclose(c.keypoints[:, 0], motions.keypoints[:, 0], atol=1e-5)
        if not ok:
            raise EvaluatorInputError(
                "lm_runs",
                f"row {name!r}: its tokenised test split does not hold the dataset's "
                "test sequences in order (was it trained on another dataset?)",
            )

    def row_rules(self, i: int, text: str, start: np.ndarray, bound: int):
        """The decoding rules of corpus sequence ``i`` under instruction ``text`` (cached).

        Args:
            i: the corpus row.
            text: its instruction.
            start: (J_max,) the object's joint values at the start (zero-padded).
            bound: the output's length bound (frames).
        """
        from policies.lm.context_tokens import start_tokens
        from policies.lm.decode_rules import RowRules, rules_for

        key = (int(i), text)
        if key not in self.rules_cache:
            c, tok = self.corpus, self.policy.tokenizer
            obj = motion_object(tuple(c.object_keys[int(c.object_id[i])]))
            j = int(c.joint[i])
            q0 = np.asarray(start[: obj.num_joints], dtype=np.float64)
            probe = start_tokens(tok, obj, j, q0)[0]
            rules = rules_for(tok, self.policy.model.vocab, obj, j, q0, text, probe, bound)
            self.rules_cache[key] = RowRules(rules, obj, j, q0)
        return self.rules_cache[key]

    def _draw(self, task, idx, part, prompts, texts, cond, seed, starts):
        """One batch of outputs, under the rules when the row keeps them."""
        from policies.lm.constraint import ColumnMask, known_grasp
        from policies.lm.decode_rules import generate_rows_with_rules
        from policies.lm.generate import generate
        from policies.lm.prompts import known_frames

        model, cfg = self.policy.model, self.policy.config
        batch = [prompts[n] for n in part]
        if not self.rules:
            return generate(model, cond, batch, self.sampling, seed=seed)
        if task == "generation":
            if starts is None:
                raise EvaluatorInputError("starts", "the decoding rules need the start states")
            bound = batch[0].length_bounds(cfg)[1]
            rows = [self.row_rules(idx[n], texts[n], starts[n], bound) for n in part]
            tok = self.policy.tokenizer
            return generate_rows_with_rules(model, tok, cond, batch, self.sampling, seed, rows)
        masks = []
        for n in part:  # prompts of one length may hold sequences of different K
            t = self.corpus.sequence_tokens(idx[n])
            kept = torch.as_tensor(known_frames(task, len(t), cfg))
            masks.append(known_grasp(model.vocab, t, kept))
        if masks[0] is None:
            return generate(model, cond, batch, self.sampling, seed=seed)
        rule = ColumnMask(masks[0].column, cfg.columns, torch.stack([m.mask for m in masks]))
        return generate(model, cond, batch, self.sampling, seed=seed, constraints=[rule])

    def tokens(
        self, task: str, idx: np.ndarray, seed: int, texts=None, starts=None
    ) -> list[torch.Tensor]:
        """Full (K, columns) tokens for corpus sequences ``idx`` (known frames merged in).

        ``starts``: (len(idx), J_max) the objects' joint values at the start (the motions'
        ``start``), needed by the generation rules.
        """
        from policies.lm.prompts import eval_prompt

        c, cfg = self.corpus, self.policy.config
        texts = [c.instruction[i] for i in idx] if texts is None else list(texts)
        vocab = self.policy.model.vocab
        prompts = [eval_prompt(task, c.sequence_tokens(i), vocab, cfg) for i in idx]
        groups: dict[tuple, list[int]] = {}  # a batch needs prompts of one length and bounds
        for n, p in enumerate(prompts):
            groups.setdefault((len(p.ids), p.length_bounds(cfg)), []).append(n)
        gen: dict[int, torch.Tensor] = {}
        for members in groups.values():
            for s in range(0, len(members), GEN_CHUNK):
                part = members[s : s + GEN_CHUNK]
                cond = self.maker.cond(np.asarray(idx)[part], [texts[n] for n in part])
                draw = np.random.SeedSequence([seed, len(gen), s]).generate_state(1)[0]
                outs = self._draw(task, idx, part, prompts, texts, cond, int(draw), starts)
                gen.update(zip(part, outs, strict=True))
        out: list[torch.Tensor] = []
        for n, i in enumerate(idx):
            g = gen[n]
            if task == "generation":
                out.append(g if len(g) else c.sequence_tokens(i)[:1])
            else:
                full = c.sequence_tokens(i).clone()
                fr = prompts[n].output_frames
                assert fr is not None, "a context task's prompt fixes its output frames"
                m = min(len(g), len(fr))
                full[fr[:m]] = g[:m]
                out.append(full)
        return out

    @torch.no_grad()
    def decode(
        self,
        tokens: list[torch.Tensor],
        motions: MotionSet,
        carry: bool = False,
        join: str | None = None,
    ) -> MotionSet:
        """Motions decoded from tokens (one batched decoder call), resampled to the motions' K
        keyframes.

        Args:
            tokens: each motion's (M, columns) keyframe tokens.
            motions: the real motions (objects, joints, starts, hand shapes; their hand
                parameters when joining).
            carry: generation: the first keyframe's wrist carried with the moved part
                (:func:`policies.lm.follow_part.follow_part`).
            join: ``"prediction"`` or ``"interpolation"``: the task's known keyframes are the
                real motions' and the generated ones are joined to them
                (:func:`policies.lm.join_known.join_known`); ``None``: as decoded.
        """
        K = motions.num_frames
        tok = self.policy.tokenizer
        objs = [motion_object(tuple(k)) for k in motions.object_keys]
        lens = [len(t) for t in tokens]
        dev = next(tok.model.parameters()).device
        obj_idx = torch.cat(
            [
                torch.full((n,), tok.objects.add(o), dtype=torch.int64)
                for n, o in zip(lens, objs, strict=True)
            ]
        )
        shape = torch.cat(
            [
                torch.as_tensor(motions.hand_params(i)[3], dtype=torch.float32)[None].expand(n, 10)
                for i, n in enumerate(lens)
            ]
        )
        joint = torch.cat(
            [torch.full((n,), int(motions.joint[i]), dtype=torch.int64) for i, n in enumerate(lens)]
        )
        out = tok.model.decode(
            torch.cat(tokens).to(dev), obj_idx.to(dev), tok.objects, shape.to(dev), joint.to(dev)
        )
        parts = {
            k: torch.split(getattr(out, k).cpu(), lens)
            for k in ("keypoints", "rot", "pose", "trans")
        }
        jv = None if out.joint_vec is None else torch.split(out.joint_vec.cpu(), lens)
        kp, dq, rot, pose, trans = [], [], [], [], []
        for n, obj in enumerate(objs):
            j = int(motions.joint[n])
            lo, hi = (float(v) for v in obj.joint_ranges[j])
            start = float(motions.start[n, j])
            if jv is not None:
                axis = obj.joint_axis_world(j, None)
                value = np.clip(jv[n].numpy() @ (axis / np.linalg.norm(axis)), lo, hi)
            else:
                value = np.full(lens[n], start)
            r, p, t, k = (
                resample(parts[a][n].numpy(), K) for a in ("rot", "pose", "trans", "keypoints")
            )
            value = resample(value, K)
            if carry or join is not None:
                r, p, t, k, value = self._joined(r, p, t, obj, j, motions, n, value, join)
            kp.append(k)
            dq.append(value - start)
            rot.append(r)
            pose.append(p)
            trans.append(t)
        return motions.replace(*(np.stack(a) for a in (kp, dq, rot, pose, trans)))

    def _joined(self, rot, pose, trans, obj, joint: int, motions: MotionSet, n: int, value, join):
        """(rot, pose, trans, keypoints, joint values) of one decoded motion (K keyframes) with
        its wrist carried with the part, its fingers held at the grasp and its grasp brought
        onto it (``join`` None: :mod:`policies.lm.finger_hold`,
        :mod:`policies.lm.contact_closure`) or joined to the real known keyframes."""
        from policies.lm.follow_part import follow_part
        from policies.lm.join_known import KnownFrames, join_known

        real_rot, real_pose, real_trans, real_shape = motions.hand_params(n)
        q0 = np.asarray(motions.start[n, : obj.num_joints], dtype=np.float64)  # zero-padded
        q = np.repeat(q0[None], len(rot), 0)
        q[:, joint] = value
        hand = self.policy.tokenizer.model.hand
        dev = next(self.policy.tokenizer.model.parameters()).device
        if join is None:  # as propose does: carried, and the grasp brought onto the part
            from policies.lm.contact_closure import close_contact_gap
            from policies.lm.finger_hold import hold_fingers

            rot, trans = follow_part(rot, trans, obj, joint, q)
            pose = hold_fingers(pose)  # the fingers held at the grasp, as propose holds them
            # (the joint values stay as decoded: no start anchoring, no end on the amount)
            rot, trans = close_contact_gap(
                rot, pose, trans, hand, obj, joint, q, 0, real_shape, dev
            )
        else:
            known = np.ones(len(rot), dtype=bool)
            known[scored_frames(join, len(rot), self.policy.config)] = False
            real_value = motions.start[n, joint] + motions.joint_delta[n]
            real = KnownFrames(real_rot, real_pose, real_trans, known, real_value)
            rot, pose, trans, value = join_known(rot, pose, trans, q, obj, joint, real)
        shape = torch.as_tensor(real_shape, dtype=torch.float32)[None]
        kp = hand(
            *(torch.as_tensor(a, dtype=torch.float32).to(dev) for a in (rot, pose, trans)),
            shape.expand(len(rot), 10).to(dev),
        ).keypoints
        return rot, pose, trans, kp.cpu().numpy(), value

    def __call__(self, task: str, motions: MotionSet, seed: int, idx=None) -> Completion:
        """Samples the task for the motions (corpus rows ``idx``, default all in order)."""
        idx = np.arange(len(motions)) if idx is None else np.asarray(idx)
        tokens = self.tokens(task, idx, seed, starts=motions.start)
        carry = self.follow and task == "generation"
        join = task if self.follow and task != "generation" and motions.has_hand else None
        decoded = self.decode(tokens, motions, carry, join)
        gen = _merge_known(task, motions, decoded, self.policy.config)
        t = np.concatenate([x.numpy() for x in tokens]).astype(np.int64)
        return Completion(gen, t, int(self.policy.config.codebook_size))


class RetrievalRow:
    """Nearest training motion of the same category by instruction, as a row.

    In prediction and interpolation the retrieved motion is moved so that its wrist meets the
    real one at the last known frame (and, for interpolation, blends to meet it at the first
    frame after the gap).

    Args:
        retrieval: the :class:`~policies.evaluator.baselines.Retrieval` of the training split.
        config: the language model's configuration (the tasks' splits).
    """

    def __init__(self, retrieval, config: LMConfig):
        self.retrieval = retrieval
        self.config = config

    def __call__(self, task: str, motions: MotionSet, seed: int) -> Completion:
        r = self.retrieval(motions)
        if task == "generation":
            return Completion(r)
        K = motions.num_frames
        known, (a, b) = task_split(task, K, self.config)
        frames = np.arange(K)
        real_w, ret_w = motions.keypoints[:, :, 0], r.keypoints[:, :, 0]
        if task == "prediction":
            off = np.repeat((real_w[:, known - 1] - ret_w[:, known - 1])[:, None], K, 1)
        else:
            o0, o1 = real_w[:, a - 1] - ret_w[:, a - 1], real_w[:, b] - ret_w[:, b]
            w = np.clip((frames - (a - 1)) / max(b - (a - 1), 1), 0, 1)[None, :, None]
            off = (1 - w) * o0[:, None] + w * o1[:, None]
        moved = r.replace(
            r.keypoints + off[:, :, None], r.joint_delta, r.rot, r.pose, r.trans + off
        )
        return Completion(_merge_known(task, motions, moved, self.config))


class RegressorRow:
    """The continuous regressor as a row (generation only)."""

    def __init__(self, regressor):
        self.regressor = regressor

    def __call__(self, task: str, motions: MotionSet, seed: int) -> Completion:
        if task != "generation":
            raise EvaluatorInputError("task", "the regressor baseline only generates")
        return Completion(self.regressor(motions))


class HoldRow:
    """The last known frame held over the scored frames (prediction and interpolation)."""

    def __init__(self, config: LMConfig):
        self.config = config

    def __call__(self, task: str, motions: MotionSet, seed: int) -> Completion:
        K = motions.num_frames
        known, (a, _) = task_split(task, K, self.config)
        last = known - 1 if task == "prediction" else a - 1
        held = motions.replace(
            *(
                np.repeat(getattr(motions, k)[:, last : last + 1], K, 1)
                for k in ("keypoints", "joint_delta", "rot", "pose", "trans")
            )
        )
        return Completion(_merge_known(task, motions, held, self.config))


class LinearRow:
    """The gap filled linearly between the frames either side of it (interpolation)."""

    def __init__(self, config: LMConfig):
        self.config = config

    def __call__(self, task: str, motions: MotionSet, seed: int) -> Completion:
        K = motions.num_frames
        _, (a, b) = task_split(task, K, self.config)
        w = np.clip((np.arange(K) - (a - 1)) / max(b - (a - 1), 1), 0, 1)

        def lerp(x):
            x = np.asarray(x)
            sh = (1, K) + (1,) * (x.ndim - 2)
            return (1 - w.reshape(sh)) * x[:, a - 1 : a] + w.reshape(sh) * x[:, b : b + 1]

        filled = motions.replace(
            *(
                lerp(getattr(motions, k))
                for k in ("keypoints", "joint_delta", "rot", "pose", "trans")
            )
        )
        return Completion(_merge_known("interpolation", motions, filled, self.config))
