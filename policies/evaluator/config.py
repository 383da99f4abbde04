"""The evaluator's configuration (``evaluator_config.json``) and its training settings."""

from __future__ import annotations

from dataclasses import dataclass

from haoi_envs.config import JsonConfig, check_float, check_int
from policies.evaluator.errors import EvaluatorInputError

CONFIG_FILE = "evaluator_config.json"


def _check_int(name: str, v, lo: int) -> None:
    check_int(name, v, lo, error=EvaluatorInputError)


def _check_float(name: str, v, lo: float, hi: float = float("inf"), open_lo: bool = False) -> None:
    check_float(name, v, lo, hi, open_lo, error=EvaluatorInputError)


class _Config(JsonConfig):
    """The shared JSON round trip (:class:`haoi_envs.config.JsonConfig`), with the evaluator's
    errors."""

    @classmethod
    def config_error(cls, what: str, message: str) -> Exception:
        return EvaluatorInputError(what, message)


@dataclass(frozen=True)
class EvaluatorConfig(_Config):
    """Architecture of the evaluator and the motion rule it reads.

    Motions are compared at keyframes: every ``frame_stride``-th source frame, at most
    ``max_frames`` of them (the language model's sequence rule, :mod:`policies.lm.sequences`);
    a language model whose rule differs is refused, because its motions would be read at
    another rate.

    Attributes:
        feature_dim: width D of the shared feature space.
        hidden_dim: width of both encoders.
        num_layers: transformer layers of the motion encoder.
        num_heads: attention heads of the motion encoder and of the text pooling.
        text_dim: width of the frozen sentence encoder's token states (384: all-MiniLM-L6-v2).
        max_text_tokens: word pieces kept per instruction.
        frame_stride: source frames per keyframe.
        max_frames: keyframes at most per motion.
        feature_scale: features are unit vectors times this radius, so Euclidean distances
            (MMDist, FID, Diversity) read on the literature's scale of a few units.
        temperature: InfoNCE temperature on cosine similarities.
        dropout: dropout of both encoders while training.
        dataset_manifest_sha256: SHA-256 of the training dataset's ``manifest.json`` (set by
            the trainer; a report on another dataset warns).
        schema_version: the dataset schema version it was trained on.
    """

    feature_dim: int = 128
    hidden_dim: int = 256
    num_layers: int = 2
    num_heads: int = 4
    text_dim: int = 384
    max_text_tokens: int = 48
    frame_stride: int = 8
    max_frames: int = 32
    feature_scale: float = 4.0
    temperature: float = 0.07
    dropout: float = 0.1
    dataset_manifest_sha256: str = ""
    schema_version: int = 0

    def __post_init__(self) -> None:
        for name, lo in (
            ("feature_dim", 2),
            ("hidden_dim", 4),
            ("num_layers", 1),
            ("num_heads", 1),
            ("text_dim", 1),
            ("max_text_tokens", 4),
            ("frame_stride", 1),
            ("max_frames", 2),
            ("schema_version", 0),
        ):
            _check_int(name, getattr(self, name), lo)
        if self.hidden_dim % self.num_heads:
            raise EvaluatorInputError(
                "num_heads", f"{self.num_heads} does not divide hidden_dim {self.hidden_dim}"
            )
        _check_float("feature_scale", self.feature_scale, 0.0, open_lo=True)
        _check_float("temperature", self.temperature, 0.0, open_lo=True)
        _check_float("dropout", self.dropout, 0.0, 0.9)


@dataclass(frozen=True)
class EvaluatorTrainConfig(_Config):
    """How one evaluator run trains.

    Attributes:
        data: the HAOI-Lang dataset directory (its train split trains, its val split selects).
        out: the run directory (resumed when it holds a checkpoint).
        steps: optimisation steps.
        batch_size: matched text-motion pairs per step (the rest of the batch are negatives).
        lr: peak AdamW learning rate.
        lr_schedule: ``"cosine"`` (decay after ``warmup_steps`` of linear warm-up) or
            ``"constant"``.
        warmup_steps: linear warm-up steps of the cosine schedule.
        weight_decay: AdamW weight decay.
        val_every: steps between validations and checkpoints.
        seed: seed of the initialisation and of the batches.
        device: ``"auto"``, ``"cpu"`` or ``"cuda"``.
        progress: show a progress bar.
        resume: continue from the run's checkpoint.
    """

    data: str
    out: str
    steps: int = 1500
    batch_size: int = 256
    lr: float = 1e-3
    lr_schedule: str = "cosine"
    warmup_steps: int = 50
    weight_decay: float = 0.01
    val_every: int = 250
    seed: int = 0
    device: str = "auto"
    progress: bool = True
    resume: bool = True

    def __post_init__(self) -> None:
        for name, lo in (
            ("steps", 1),
            ("batch_size", 2),
            ("val_every", 1),
            ("seed", 0),
            ("warmup_steps", 0),
        ):
            _check_int(name, getattr(self, name), lo)
        _check_float("lr", self.lr, 0.0, open_lo=True)
        _check_float("weight_decay", self.weight_decay, 0.0)
        from haoi_envs.errors import check_choice

        check_choice("device", self.device, ("auto", "cpu", "cuda"))
        check_choice("lr_schedule", self.lr_schedule, ("cosine", "constant"))
