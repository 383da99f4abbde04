"""The language model's configuration (saved as ``lm_config.json`` beside each checkpoint)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from haoi_envs.config import JsonConfig, check_float, check_int
from haoi_envs.errors import check_choice
from policies.lm.errors import LMInputError

CONFIG_FILE = "lm_config.json"
BACKBONES: tuple[str, ...] = ("small", "hf")
"""``"small"``: a decoder-only transformer trained from scratch (the default, CPU-trainable);
``"hf"``: a Hugging Face causal LM from a local directory with LoRA
(:mod:`policies.lm.hf_backbone`)."""
TASKS: tuple[str, ...] = ("generation", "prediction", "interpolation")
"""The three tasks of one model, chosen by the prompt (:mod:`policies.lm.prompts`)."""
LORA_TARGETS: tuple[str, ...] = ("q_proj", "v_proj", "embed_tokens", "lm_head")
"""The paper's LoRA target modules."""


def _check_int(name: str, v, lo: int) -> None:
    check_int(name, v, lo, error=LMInputError)


def _check_float(name: str, v, lo: float, hi: float = math.inf, open_lo: bool = False) -> None:
    check_float(name, v, lo, hi, open_lo, error=LMInputError)


class _JsonConfig(JsonConfig):
    """The shared JSON round trip (:class:`haoi_envs.config.JsonConfig`), with the language
    model's errors."""

    @classmethod
    def config_error(cls, what: str, message: str) -> Exception:
        return LMInputError(what, message)


@dataclass(frozen=True)
class LMConfig(_JsonConfig):
    """Architecture, prompts and objective of the manipulation language model.

    The vocabulary's codebook ranges, the sequence rule and the tokenizer it speaks are part of
    the model: a run refuses a tokenizer whose columns, codebook size or checksum differ.

    Sequence rule: the model speaks *keyframes*. A sequence of T frames is read at
    ``K = ceil((T - 1) / frame_stride) + 1`` frames evenly spaced over [0, T - 1] (rounded);
    when K would exceed ``max_frames`` the stride grows to fit (never a silent cut). Decoded
    keyframes are interpolated back to ``(K - 1) * frame_stride + 1`` frames
    (:func:`policies.lm.sequences.upsample`).

    Attributes:
        token_names: the tokenizer's token columns, e.g. ``("g", "l", "r1", "j")``.
        codebook_size: entries per tokenizer codebook.
        tokenizer_sha256: SHA-256 of the tokenizer's ``model.safetensors`` ("" to skip the check).
        backbone: one of :data:`BACKBONES`.
        d_model: embedding width.
        num_layers: transformer blocks.
        num_heads: attention heads.
        dropout: dropout in the blocks.
        text_dim: width of the sentence encoder's per-token states (384: all-MiniLM-L6-v2).
        max_text_tokens: sentence-encoder tokens kept per instruction (longer ones are cut at
            the end; the instructions of HAOI-Lang are 20-40).
        object_points: points of the object's cloud at the first joint state.
        object_tokens: prefix tokens the object's point features are projected to.
        frame_stride: source frames per keyframe (see the sequence rule).
        max_frames: keyframes per sequence at most (the output's length bound).
        min_frames: keyframes a generated sequence has at least.
        task_weights: sampling weights of generation, prediction, interpolation in training.
        prediction_fraction: the known share of the frames in prediction (the paper's 20%).
        gap_fraction: (lo, hi) share of the frames an interpolation gap takes (the paper's
            40-50%).
        corrupt_prob: share of the teacher-forced output tokens replaced by a random id of the
            same column in training (exposure bias; T2M-GPT's remedy).
        env_instruction_prob: share of training prompts whose instruction is replaced by the
            environments' task sentence ("Open the laptop's screen to 86 degrees.") built from
            the sequence's goal, so both phrasings are understood.
        use_nll: train with L_NLL.
        lambda_temp: weight of L_temp, the pose-consistency term (0 switches it off; the
            paper's is 1.0).
        lambda_joint: weight of L_J, the moved joint's value decoded from the soft tokens of
            each output keyframe against the real keyframe's, in units of the amount tolerance
            (:func:`~policies.lm.temporal_loss.joint_value_loss`; 0 switches it off).
        grasp_weight: weight of L_NLL on the first output keyframe of generation prompts,
            relative to every other target id. That keyframe is the grasp: where on the part,
            on which side and with the palm which way the hand holds, decided from the
            instruction and the object alone (every later keyframe mostly continues its
            predecessors, so at weight 1 the grasp is a few of a sequence's target ids).
            Decoding keeps the named side whatever the weight
            (:mod:`policies.lm.side_constraint`).
        temp_every: compute L_temp (and L_J) every this many steps (they decode through the
            tokenizer; every step costs about a quarter more training time on the CPU).
        timestep: seconds between the frames of an upsampled sequence at the first training
            sequence's period (set from the dataset; informative only: a decoded sequence's own
            period follows from its motion, :mod:`policies.lm.motion_timing`).
        hf_model_dir: the Hugging Face model directory (``backbone="hf"``).
        lora_rank: LoRA rank (the paper's 16).
        lora_alpha: LoRA scaling (32).
        lora_dropout: LoRA dropout (0.05).
        lora_targets: LoRA target modules (the paper's q_proj, v_proj, embed_tokens, lm_head).
    """

    token_names: tuple[str, ...] = ("g", "l", "r1", "j")
    codebook_size: int = 1024
    tokenizer_sha256: str = ""
    backbone: str = "small"
    d_model: int = 256
    num_layers: int = 4
    num_heads: int = 4
    dropout: float = 0.1
    text_dim: int = 384
    max_text_tokens: int = 48
    object_points: int = 512
    object_tokens: int = 4
    frame_stride: int = 8
    max_frames: int = 32
    min_frames: int = 4
    task_weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    prediction_fraction: float = 0.2
    gap_fraction: tuple[float, float] = (0.4, 0.5)
    corrupt_prob: float = 0.05
    env_instruction_prob: float = 0.25
    use_nll: bool = True
    lambda_temp: float = 1.0
    lambda_joint: float = 0.0
    grasp_weight: float = 1.0
    temp_every: int = 4
    timestep: float = 0.02
    hf_model_dir: str = ""
    lora_rank: int = 16
    lora_alpha: int = 32
    lora_dropout: float = 0.05
    lora_targets: tuple[str, ...] = LORA_TARGETS

    def __post_init__(self) -> None:
        check_choice("backbone", self.backbone, BACKBONES)
        for name in (
            "codebook_size",
            "d_model",
            "num_layers",
            "num_heads",
            "text_dim",
            "max_text_tokens",
            "object_points",
            "object_tokens",
            "frame_stride",
            "max_frames",
            "min_frames",
            "temp_every",
            "lora_rank",
            "lora_alpha",
        ):
            _check_int(name, getattr(self, name), 1)
        if self.d_model % self.num_heads:
            raise LMInputError("num_heads", f"must divide d_model={self.d_model}")
        if self.min_frames > self.max_frames:
            raise LMInputError("min_frames", f"must be <= max_frames={self.max_frames}")
        if self.max_frames < 3:
            raise LMInputError(
                "max_frames",
                "must be >= 3 (prediction and interpolation need known and unknown frames)",
            )
        for name in ("dropout", "corrupt_prob", "env_instruction_prob", "lora_dropout"):
            _check_float(name, getattr(self, name), 0.0, 1.0)
        _check_float("lambda_temp", self.lambda_temp, 0.0)
        _check_float("lambda_joint", self.lambda_joint, 0.0)
        _check_float("grasp_weight", self.grasp_weight, 0.0)
        _check_float("timestep", self.timestep, 0.0, open_lo=True)
        _check_float("prediction_fraction", self.prediction_fraction, 0.0, 1.0, open_lo=True)
        if len(self.task_weights) != len(TASKS) or sum(self.task_weights) <= 0:
            raise LMInputError(
                "task_weights",
                f"needs {len(TASKS)} weights {TASKS} with a positive sum, got {self.task_weights}",
            )
        for w in self.task_weights:
            _check_float("task_weights", w, 0.0)
        lo, hi = self.gap_fraction if len(self.gap_fraction) == 2 else (-1.0, -1.0)
        if not 0.0 < lo <= hi < 1.0:
            raise LMInputError(
                "gap_fraction", f"must be (lo, hi) with 0 < lo <= hi < 1, got {self.gap_fraction}"
            )
        if not self.use_nll and self.lambda_temp == 0 and self.lambda_joint == 0:
            raise LMInputError("use_nll", "with lambda_temp=0 no loss term is left")
        if not self.token_names:
            raise LMInputError("token_names", "must name the tokenizer's columns")

    @property
    def columns(self) -> int:
        """Tokens per keyframe."""
        return len(self.token_names)

    @property
    def max_output_tokens(self) -> int:
        """Output ids at most: ``<HO>``, the frames, ``<HO>``."""
        return self.max_frames * self.columns + 2

    @property
    def max_prompt_tokens(self) -> int:
        """Discrete prompt ids at most (``<SG>``, known frames, ``<GAP>``, ``<EG>``)."""
        return self.max_frames * self.columns + 3
