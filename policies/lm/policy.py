"""The token-model policy: instructions and objects to MANO-like trajectories, and to env actions.

>>> policy = TokenPolicy.load("runs/lm")                      # JSON + safetensors, no code run
>>> seqs = policy.propose("Open the laptop's screen to 90 degrees.", obj, n=4, seed=0)
>>> seqs[0].arrays["hand_rot"].shape, seqs[0].tokens.shape   # (T, 3), (K, 4)
>>> env = gym.make("haoi_envs/Laptop-MANO-v0", instance=3)
>>> episode = policy.run_episode(env, seed=0)                 # plans from the env, then tracks

Proposed sequences come back in the dataset's sequence format (:class:`GeneratedSequence`), so
rendering, retargeting and the physics check read them as they read dataset sequences.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np
import torch

from haoi_envs.data.schema import OBJECT_Q
from haoi_envs.errors import check_choice
from policies.lm.checkpoint import (
    TOKENIZER_DIR,
    check_tokenizer,
    load_lm_checkpoint,
    load_model_state,
    tokenizer_checksum,
)
from policies.lm.conditioning import conditioning, object_inputs
from policies.lm.config import TASKS, LMConfig
from policies.lm.context_tokens import context_frames, context_tokens, start_tokens
from policies.lm.errors import LMCheckpointError, LMInputError
from policies.lm.generate import DEFAULT_SAMPLING, SamplingConfig, generate
from policies.lm.generated_sequence import (
    KEYFRAMES,
    TASK_KEY,
    GeneratedSequence,
    decode_sequence,
    load_sequence,
)
from policies.lm.join_known import KnownFrames
from policies.lm.prompts import build_prompt, eval_split
from policies.lm.text_encoder import SentenceEncoder

__all__ = [
    "KEYFRAMES",
    "PLAN_SAMPLING",
    "TASK_KEY",
    "GeneratedSequence",
    "TokenPolicy",
    "load_sequence",
]

PLAN_SAMPLING = SamplingConfig(temperature=0.0)
"""Greedy decoding: the plans a controller executes (``benchmarks/bench_lm.py`` compares the
physics check's pass rate of greedy plans and of samples at temperature 1)."""


class TokenPolicy:
    """The frozen tokenizer and the language model, proposing hand trajectories.

    Args:
        model: the language model.
        tokenizer: the tokenizer it speaks.
        device: where both run.
    """

    def __init__(self, model, tokenizer, device: str | torch.device = "cpu"):
        self.model = model.eval()
        self.tokenizer = tokenizer
        self.config: LMConfig = model.config
        self.encoder = SentenceEncoder(self.config.max_text_tokens)
        self.device = torch.device(device)

    @classmethod
    def load(cls, run: str | os.PathLike, device: str | torch.device = "cpu") -> TokenPolicy:
        """Loads a ``haoi train lm`` run (its latest checkpoint and its copy of the tokenizer).

        Raises:
            LMCheckpointError: a missing, damaged or foreign run, or a tokenizer that does not
                match the one the model was trained on.
        """
        from policies.lm.trainer import build_model
        from policies.tokenizer import Tokenizer

        ck = load_lm_checkpoint(run)
        tok_dir = os.path.join(ck.run, TOKENIZER_DIR)
        if not os.path.isdir(tok_dir):
            raise LMCheckpointError(ck.path, f"no {TOKENIZER_DIR}/ beside the checkpoints")
        tok_ck, sha = tokenizer_checksum(tok_dir)
        tokenizer = Tokenizer.load(tok_ck, device=device)
        check_tokenizer(ck.config, tokenizer, sha, tok_dir)
        model = build_model(ck.config, stage=ck.state.get("stage", "full"))
        load_model_state(model, ck.model_state, ck.path)
        return cls(model.to(device), tokenizer, device)

    # ------------------------------------------------------------------ proposing
    def _context_tokens(self, context, obj, joint: int) -> torch.Tensor:
        """(K, columns) tokens of a context (:func:`policies.lm.context_tokens.context_tokens`)."""
        return context_tokens(self.tokenizer, self.config, context, obj, joint)

    def propose(
        self,
        instruction: str,
        obj,
        task: str = "generation",
        context=None,
        n: int = 1,
        seed: int | None = None,
        joint: int | None = None,
        q_start: np.ndarray | None = None,
        sampling: SamplingConfig = DEFAULT_SAMPLING,
        shape: np.ndarray | None = None,
        rerank: int = 1,
        keep_side: bool = True,
        keep_amount: bool = True,
        keep_reach: bool = True,
        keep_grasp: bool = True,
        follow: bool = True,
        keep_orientation: bool = True,
        keep_push: bool = True,
        keep_touch: bool = True,
        keep_fingers: bool = True,
        keep_end: bool = True,
    ) -> list[GeneratedSequence]:
        """Proposes n trajectories for an instruction and an object.

        Args:
            instruction: what to do, e.g. "Open the laptop's screen to 90 degrees.".
            obj: the :class:`~haoi_envs.objects.ArticulatedObject`.
            task: ``"generation"``, ``"prediction"`` or ``"interpolation"``.
            context: prediction and interpolation: the known sequence, as (K, columns) tokens or
                a dataset-format mapping of frames (tokenised here). Prediction reads its first
                ``round(0.2 K)`` keyframes; interpolation all but the middle 45%.
            n: samples.
            seed: seed of the draws (the same seed gives the same sequences).
            joint: the joint to move (default: the object's only joint; required with several).
            q_start: (J,) the object's joint values at the start (default: the context's first
                ``object_q`` row, else all joints closed).
            sampling: temperature, top-k, top-p, cache.
            shape: (10,) hand shape (default: the mean hand).
            rerank: sample ``rerank * n`` proposals and return the ``n`` most consistent with
                the instruction's stated amount and side (:mod:`policies.lm.rerank`), best
                first; 1 (the default): the samples as drawn. Useless with greedy decoding
                (every sample is the same).
            keep_side: generation: draw the grasp only among the <g> entries whose hand holds
                the part on the side and at the grasp region the instruction names
                (:mod:`policies.lm.side_constraint`, :mod:`policies.lm.region_constraint`),
                facing the way it says (with ``keep_orientation``); no effect when it names
                none of these.
            keep_amount: generation: keep every <j> between the start and the stated amount
                and close the output only once there (:mod:`policies.lm.amount_constraint`;
                no effect when the instruction states no amount).
            keep_reach: generation: draw again each output whose grasp keyframe holds no
                fingertip within reach of the moved part (:mod:`policies.lm.reach_constraint`).
            keep_grasp: prediction and interpolation: draw <g> among the entries the known
                frames use (:func:`policies.lm.constraint.known_grasp`).
            follow: generation: carry the grasp keyframe's wrist with the moved part by the
                decoded joint's change (:mod:`policies.lm.follow_part`; the fingers as
                ``keep_fingers`` says, the joint's end as ``keep_end`` says). Prediction and
                interpolation with a context of frames: keep the context's known keyframes and
                join the generated ones to them (:mod:`policies.lm.join_known`).
            keep_orientation: generation, with ``keep_side``: the grasp's palm and fingers
                face the way the instruction says (:mod:`policies.lm.orientation_constraint`).
            keep_push: generation, with ``keep_reach``: the grasp keyframe must also hold a
                keypoint within reach on the part's pushing side, where its surface moves away
                from the hand as the joint goes the instruction's way (or, where the words
                leave it open, the output's own decoded way;
                :func:`policies.lm.reach_constraint.push_ok`).
            keep_touch: generation, with ``follow``: a grasp left a little off the moved
                part's pushing side at the start is moved onto it, and carried with the part
                from there (:mod:`policies.lm.contact_closure`).
            keep_fingers: generation, with ``follow``: the fingers keep the grasp keyframe's
                articulation while the hand is carried (:mod:`policies.lm.finger_hold`);
                ``False``: every keyframe's fingers as decoded.
            keep_end: generation, with ``keep_amount`` and ``follow``: where the stated
                amount's <j> rule applies, the joint's planned motion ends on the stated value
                nearest its decoded end when that lies within two of the rule's tolerances
                (the rule brings its last keyframe only within one of it;
                :func:`policies.lm.amount_constraint.stated_end`); ``False``: it ends where its
                last <j> decodes.

        Raises:
            LMInputError: an empty instruction, an unknown task, a missing or ill-shaped context,
                a bad joint or ``n``.
        """
        from policies.tokenizer.tokenizer import moved_joint

        check_choice("task", task, TASKS)
        if not isinstance(instruction, str) or not instruction.strip():
            raise LMInputError("instruction", f"must be a non-empty sentence, got {instruction!r}")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise LMInputError("n", f"must be a positive integer, got {n!r}")
        if isinstance(rerank, bool) or not isinstance(rerank, int) or rerank < 1:
            raise LMInputError("rerank", f"must be a positive integer, got {rerank!r}")
        n_out, n = n, n * rerank
        j = moved_joint(obj, joint)
        if q_start is None and isinstance(context, Mapping) and OBJECT_Q in context:
            q_start = np.asarray(context[OBJECT_Q])[0]
        q0 = (
            np.asarray(obj.joint_ranges)[:, 0].copy()
            if q_start is None
            else np.asarray(q_start, dtype=np.float64).reshape(-1)
        )
        oi = object_inputs(obj, j, q0, self.config.object_points)
        cfg, vocab = self.config, self.model.vocab
        if task == "generation":
            if context is not None:
                ctx = self._context_tokens(context, obj, j)
            else:  # the joint token of the start state: encode one frame with the object's J
                ctx = self._start_tokens(obj, j, q0)
            prompt = build_prompt("generation", ctx[:1], vocab)
            known_tokens = None
        else:
            if context is None:
                raise LMInputError("context", f"the {task} task needs a context sequence")
            ctx = self._context_tokens(context, obj, j)
            K = ctx.shape[0]
            if K < 3:
                raise LMInputError("context", f"needs at least 3 keyframes, got {K}")
            known, gap = eval_split(task, K, cfg)
            prompt = build_prompt(task, ctx, vocab, known=known, gap=gap)
            known_tokens = ctx
        joined = None if task == "generation" or not follow else context_frames(cfg, context, task)
        amount: tuple[float, ...] = ()
        carry = 0 if follow and task == "generation" else None  # the wrist from the grasp on
        cond = conditioning([oi] * n, [instruction] * n, self.encoder, cfg)
        if task == "generation":
            from policies.lm.decode_rules import generate_with_rules, rules_for

            probe = self._start_tokens(obj, j, q0)[0]
            bound = prompt.length_bounds(cfg)[1]
            keep = (keep_side, keep_amount, keep_reach, keep_orientation, keep_push)
            rules = rules_for(self.tokenizer, vocab, obj, j, q0, instruction, probe, bound, *keep)
            outs = generate_with_rules(
                self.model, self.tokenizer, cond, prompt, sampling, seed, rules, obj, j, q0
            )
            if keep_end and follow:
                amount = rules.amount
        else:
            from policies.lm.constraint import known_grasp
            from policies.lm.prompts import known_frames

            kept = torch.as_tensor(known_frames(task, len(ctx), cfg))
            rule = known_grasp(vocab, ctx, kept) if keep_grasp else None
            rules_ = [] if rule is None else [rule]
            outs = generate(self.model, cond, [prompt] * n, sampling, seed, constraints=rules_)
        result = []
        for out in outs:
            if known_tokens is not None:
                full = known_tokens.clone()
                frames = prompt.output_frames
                assert frames is not None, "a context task's prompt fixes its output frames"
                m = min(len(out), len(frames))
                full[frames[:m]] = out[:m]
                out = full
            if len(out) < 2:
                out = torch.cat([out, out])[:2] if len(out) else ctx[:1].repeat(2, 1)
            seq = self.to_sequence(
                out,
                obj,
                j,
                q0,
                instruction,
                task,
                shape,
                carry,
                joined,
                keep_touch,
                keep_fingers,
                amount,
            )
            result.append(seq)
        if rerank > 1:
            from policies.lm.rerank import instruction_score

            scores = [instruction_score(r.arrays, instruction, obj, j, q0) for r in result]
            result = [result[k] for k in np.argsort(scores, kind="stable")]
        return result[:n_out]

    def _start_tokens(self, obj, joint: int, q0: np.ndarray) -> torch.Tensor:
        """Tokens of one frame at the start state (:func:`.context_tokens.start_tokens`)."""
        return start_tokens(self.tokenizer, obj, joint, q0)

    def to_sequence(
        self,
        tokens: torch.Tensor,
        obj,
        joint: int,
        q0: np.ndarray,
        instruction: str,
        task: str,
        shape=None,
        follow_from: int | None = None,
        known: KnownFrames | None = None,
        touch: bool = False,
        hold: bool = False,
        amount: tuple[float, ...] = (),
    ) -> GeneratedSequence:
        """Decodes keyframe tokens into a full-rate dataset-format sequence
        (:func:`policies.lm.generated_sequence.decode_sequence`)."""
        return decode_sequence(
            self.tokenizer,
            self.config,
            tokens,
            obj,
            joint,
            q0,
            instruction,
            task,
            shape,
            follow_from,
            self.device,
            known,
            touch,
            hold,
            amount,
        )

    # ------------------------------------------------------------------ environments
    def plan_for_env(
        self,
        env,
        seed: int | None = None,
        n: int = 1,
        sampling: SamplingConfig = PLAN_SAMPLING,
        rerank: int = 1,
    ) -> list[GeneratedSequence]:
        """Proposes plans for a (reset) MANO-like environment's own instruction and object
        (``rerank``: see :meth:`propose`)."""
        u = env.unwrapped
        return self.propose(
            u.task.instruction,
            u.obj,
            "generation",
            n=n,
            seed=seed,
            joint=u.task.joint,
            q_start=u.task.start,
            sampling=sampling,
            rerank=rerank,
        )

    def run_episode(
        self,
        env,
        seed: int | None = None,
        max_steps: int | None = None,
        hold_steps: int = 15,
        sampling: SamplingConfig = PLAN_SAMPLING,
        rerank: int = 1,
        stop_at_goal: bool = True,
    ) -> dict:
        """Runs one episode: plan from the env's instruction, reset with the hand at the plan's
        first frame, track the plan.

        A controller acts on its likeliest plan: by default the plan is decoded greedily
        (:data:`PLAN_SAMPLING`); pass a sampling configuration for varied plans, and ``rerank``
        to plan with the most instruction-consistent of several samples.

        The plan's hand configurations are turned into actuator targets
        (``env.actuator_targets``) and into actions (``env.tracking_action``); the plan advances
        one frame per env step at its own rate (frames are resampled to the env's control
        period), waiting while the wrist lags by more than two steps' travel, then holds its last
        frame for ``hold_steps`` steps. With ``stop_at_goal`` the plan stops once the moved
        joint is well within the task's tolerance of its goal (the env's ``joint_error``): its
        next frame is then held (:func:`policies.lm.tracking.track_plan`).

        Returns:
            ``success`` (bool: the task holds at the episode's last step), ``steps``,
            ``joint_error`` (rad or m), ``instruction``, and the ``plan`` (a
            :class:`GeneratedSequence`).
        """
        from policies.lm.tracking import track_plan

        env.reset(seed=seed)
        plan = self.plan_for_env(env, seed=seed, sampling=sampling, rerank=rerank)[0]
        return track_plan(env, plan, seed, max_steps, hold_steps, stop_at_goal)
