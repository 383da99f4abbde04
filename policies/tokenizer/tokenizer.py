"""The user-facing tokenizer: frames of one object <-> (T, n_tokens) integer tokens."""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch

from haoi_envs.data.schema import JOINT
from policies.tokenizer.checkpoint import load_checkpoint, load_model_state, save_checkpoint
from policies.tokenizer.config import DEFAULT_SEARCH, TokenizerConfig
from policies.tokenizer.errors import TokenizerInputError
from policies.tokenizer.frames import ObjectBank, frames_from_sequence
from policies.tokenizer.model import TokenizerModel, build_model


@dataclass(frozen=True)
class DecodedFrames:
    """Frames reconstructed from tokens (object frame, metres, radians).

    Attributes:
        rot: (T, 3) wrist rotation, axis-angle.
        pose: (T, 45) finger pose, axis-angle.
        trans: (T, 3) wrist translation, m.
        keypoints: (T, 21, 3) MANO-21 keypoints, m.
        vertices: (T, 778, 3) hand mesh, m.
        joint_vec: (T, 3) the object's J (rad or m), or ``None`` for variants without <j>.
    """

    rot: torch.Tensor
    pose: torch.Tensor
    trans: torch.Tensor
    keypoints: torch.Tensor
    vertices: torch.Tensor
    joint_vec: torch.Tensor | None


def moved_joint(obj, joint: int | str | None) -> int:
    """Index of the moved joint of ``obj`` given by index or name.

    Raises:
        TokenizerInputError: ``None`` for an object with several joints, or an unknown joint.
    """
    names = [j.name for j in obj.joints]
    if joint is None:
        if len(names) > 1:
            raise TokenizerInputError(
                "joint", f"{obj.name!r} has {len(names)} joints; pass joint= one of "
                f"{list(range(len(names)))} or {names}"
            )  # fmt: skip
        return 0
    if isinstance(joint, str):
        from haoi_envs.errors import check_choice

        check_choice("joint", joint, names)
        return names.index(joint)
    j = int(np.asarray(joint))
    if not 0 <= j < max(len(names), 1):
        raise TokenizerInputError(
            "joint", f"{j} is not a joint of {obj.name!r}; valid: {list(range(len(names)))} "
            f"or {names}"
        )  # fmt: skip
    return j


class Tokenizer:
    """A trained (or fresh) hierarchical VQ-VAE tokenizer.

    >>> tok = Tokenizer.load("runs/tokenizer")           # a run or checkpoint directory
    >>> tokens = tok.encode(dataset[0], dataset.object(0))   # (T, 4) int64: g, l, r, j
    >>> out = tok.decode(tokens, dataset.object(0))          # hand params, keypoints, mesh, J

    Args:
        model: the network.
    """

    def __init__(self, model: TokenizerModel):
        self.model = model.eval()
        self.objects = ObjectBank(model.config.num_points)

    @property
    def config(self) -> TokenizerConfig:
        """The configuration."""
        return self.model.config

    @property
    def device(self) -> torch.device:
        """Where the network runs."""
        return self.model.eye6.device

    @classmethod
    def from_config(cls, config: TokenizerConfig, seed: int = 0) -> Tokenizer:
        """An untrained tokenizer, initialised deterministically from ``seed``."""
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            return cls(build_model(config))

    @classmethod
    def load(cls, path: str | os.PathLike, device: str | torch.device = "cpu") -> Tokenizer:
        """Loads the latest checkpoint of a run directory, or a checkpoint directory.

        Raises:
            CheckpointError: missing, damaged or foreign checkpoint.
        """
        ck = load_checkpoint(path)
        model = build_model(ck.config)
        load_model_state(model, ck.model_state, ck.path)
        return cls(model.to(device))

    def save(self, run_dir: str | os.PathLike, step: int = 0) -> str:
        """Writes the weights as a checkpoint of ``run_dir``; returns its directory."""
        return save_checkpoint(run_dir, self.config, self.model.state_dict(), step)

    def encode(
        self,
        frames: Mapping,
        obj,
        joint: int | str | None = None,
        search: int = DEFAULT_SEARCH,
    ) -> torch.Tensor:
        """Tokens of the frames of one sequence.

        Args:
            frames: a dataset item, or a mapping with ``hand_rot`` (T, 3), ``hand_pose``
                (T, 45), ``hand_trans`` (T, 3) and (for the <j> token) ``object_J`` (T, 3);
                optional ``hand_shape`` (10,).
            obj: the :class:`~haoi_envs.objects.ArticulatedObject` manipulated.
            joint: the moved joint (index or name); by default ``frames["joint"]``, or the
                object's only joint.
            search: candidates per searched token (``TokenizerModel.encode``): by default the
                encoder decodes :data:`~policies.tokenizer.config.DEFAULT_SEARCH` candidates of
                <g> and of <r> and keeps those nearest the frames; 1 takes the nearest entries
                (6-10x faster).

        Returns:
            (T, n_tokens) int64 tokens, columns ``config.token_names`` (``g, l, r, j`` by
            default).

        Raises:
            TokenizerInputError: missing keys or mismatched shapes.
        """
        if joint is None and JOINT in frames:
            joint = int(np.asarray(frames[JOINT]))
        batch = frames_from_sequence(frames, obj, self.objects, moved_joint(obj, joint))
        return self.model.encode(batch, search=search).cpu()

    def decode(
        self,
        tokens: torch.Tensor,
        obj,
        shape: torch.Tensor | None = None,
        joint: int | str | None = None,
    ) -> DecodedFrames:
        """Reconstructs frames from tokens.

        Args:
            tokens: (T, n_tokens) integer tokens.
            obj: the articulated object (conditions the decoders).
            shape: (10,) hand shape or ``None`` (the mean hand).
            joint: the moved joint (index or name; a dataset item's ``joint``). May be left
                out for an object with one joint.

        Raises:
            TokenizerInputError: wrong shape, dtype or out-of-range tokens; no ``joint`` for an
                object with several.
        """
        if not isinstance(tokens, torch.Tensor):
            raise TokenizerInputError("tokens", f"must be a tensor, got {type(tokens).__name__}")
        k = self.objects.add(obj)
        idx = torch.full((tokens.shape[0] if tokens.ndim else 0,), k, dtype=torch.int64)
        if shape is not None:
            shape = torch.as_tensor(shape, dtype=torch.float32).reshape(-1, 10).expand(len(idx), 10)
        j = torch.full_like(idx, moved_joint(obj, joint))
        out = self.model.decode(tokens, idx, self.objects, shape, j)
        return DecodedFrames(out.rot.cpu(), out.pose.cpu(), out.trans.cpu(), out.keypoints.cpu(),
                             out.vertices.cpu(),
                             None if out.joint_vec is None else out.joint_vec.cpu())  # fmt: skip
