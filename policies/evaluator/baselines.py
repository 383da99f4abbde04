"""The baselines of the evaluation, built in the same run on the same training split.

* :class:`Retrieval`: the training motion of the same category whose instruction is nearest
  (mean-pooled, normalised sentence embedding);
* :class:`Regressor`: a continuous regressor, instruction + object (the moved joint's axis,
  origin, type, start and limits, the moved part's and the object's bounds) -> keyframe hand
  parameters and joint change, trained with an L2 loss on the keypoints (cm^2, through the hand
  model), the normalised hand parameters and the joint change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from haoi_envs.constants import CATEGORIES
from policies.evaluator.motions import PRISMATIC_UNIT_M, MotionSet, motion_object
from policies.lm.instruction import FACTS_DIM

TEXT_DIM = 384


def sentence_embeddings(instructions: list[str], encoder=None) -> np.ndarray:
    """(N, 384) unit mean-pooled sentence embeddings of the frozen encoder."""
    from policies.lm.text_encoder import SentenceEncoder

    enc = encoder or SentenceEncoder()
    out = []
    for i in range(0, len(instructions), 256):
        s, m = enc.encode(list(instructions[i : i + 256]))
        v = (s * m[..., None]).sum(1) / m.sum(1, keepdim=True).clamp(min=1)
        out.append(torch.nn.functional.normalize(v, dim=-1).numpy())
    return np.concatenate(out)


class Retrieval:
    """Nearest training motion of the same category by instruction.

    Args:
        train: the training motions (with hand parameters).
        encoder: a sentence encoder to share, or ``None``.
    """

    def __init__(self, train: MotionSet, encoder=None):
        self.train = train
        self.encoder = encoder
        self.emb = sentence_embeddings(train.instruction, encoder)
        self.category = np.asarray(train.category)

    def nearest(self, motions: MotionSet) -> np.ndarray:
        """(S,) index of the retrieved training motion for each motion's instruction."""
        q = sentence_embeddings(motions.instruction, self.encoder)
        sims = q @ self.emb.T
        sims[np.asarray(motions.category)[:, None] != self.category[None]] = -np.inf
        return sims.argmax(1)

    def __call__(self, motions: MotionSet) -> MotionSet:
        """The retrieved motions, under the queries' instructions and objects."""
        r = self.train.take(self.nearest(motions))
        return motions.replace(r.keypoints, r.joint_delta, r.rot, r.pose, r.trans)


@dataclass(frozen=True)
class RegressorConfig:
    """The regressor's size and training.

    Attributes:
        hidden: MLP width.
        steps: Adam steps.
        batch_size: motions per step.
        lr: learning rate.
        seed: initialisation and batch seed.
    """

    hidden: int = 512
    steps: int = 1500
    batch_size: int = 128
    lr: float = 1e-3
    seed: int = 0


OBJECT_DIM = 3 + 3 + 4 + 6 + 6
"""Object features of the regressor: the moved joint's axis and origin (object frame, m), its
type and start and limits (rad, or units of 10 cm), the moved part's and the whole object's
bounds at the start (m)."""


def object_features(motions: MotionSet) -> np.ndarray:
    """(S, :data:`OBJECT_DIM`) float32 features of each motion's object and moved joint."""
    rows = []
    for key, j, start, rev in zip(
        motions.object_keys, motions.joint, motions.start, motions.revolute, strict=True
    ):
        obj = motion_object(tuple(key))
        j = int(j)
        q = np.asarray(start[: obj.num_joints], np.float64)
        unit = 1.0 if rev else PRISMATIC_UNIT_M
        lo, hi = (float(v) for v in obj.joint_ranges[j])
        part = obj.meshes(q)[obj.part_index(obj.joints[j].part)].bounds.reshape(-1)
        rows.append(
            np.concatenate(
                [
                    obj.joint_axis_world(j, q),
                    obj.joint_origin_world(j, q),
                    [float(rev), q[j] / unit, lo / unit, hi / unit],
                    part,
                    np.asarray(obj.bounds(q)).reshape(-1),
                ]
            )
        )
    return np.asarray(rows, np.float32)


def _inputs(motions: MotionSet, emb: np.ndarray) -> torch.Tensor:
    cat = np.eye(len(CATEGORIES), dtype=np.float32)[motions.category_index()]
    rev = np.asarray(motions.revolute, np.float32)[:, None]
    parts = [emb, motions.facts, cat, rev, object_features(motions)]
    return torch.from_numpy(np.concatenate(parts, 1).astype(np.float32))


class Regressor(nn.Module):
    """Instruction (+ parsed numbers, category, joint type, object features) -> K keyframes of
    hand parameters
    (rot 3, pose 45, trans 3) and the joint change.

    Args:
        frames: keyframes K.
        hidden: MLP width.
    """

    OUT = 3 + 45 + 3 + 1

    def __init__(self, frames: int, hidden: int = 512):
        super().__init__()
        self.frames = frames
        n_in = TEXT_DIM + FACTS_DIM + len(CATEGORIES) + 1 + OBJECT_DIM
        self.net = nn.Sequential(
            nn.Linear(n_in, hidden),
            nn.GELU(),
            nn.Linear(hidden, hidden),
            nn.GELU(),
            nn.Linear(hidden, frames * self.OUT),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, K, 52) hand parameters and joint change (joint units) from (B, n_in) inputs."""
        return self.net(x).reshape(len(x), self.frames, self.OUT)


class RegressorBaseline:
    """Trains a :class:`Regressor` on training motions and predicts motions for instructions.

    Args:
        train: the training motions (with hand parameters).
        config: size and training.
        encoder: a sentence encoder to share, or ``None``.
        progress: show a progress bar.
    """

    def __init__(
        self,
        train: MotionSet,
        config: RegressorConfig = RegressorConfig(),
        encoder=None,
        progress: bool = False,
    ):
        from haoi_envs.hand import ManoLikeHand

        if not train.has_hand:
            raise ValueError("the regressor trains on motions with hand parameters")
        self.encoder = encoder
        self.hand = ManoLikeHand()
        torch.manual_seed(config.seed)
        K = train.num_frames
        self.model = Regressor(K, config.hidden)
        x = _inputs(train, sentence_embeddings(train.instruction, encoder))
        unit = np.where(train.revolute, 1.0, PRISMATIC_UNIT_M)[:, None]
        y = torch.from_numpy(
            np.concatenate(
                [train.rot, train.pose, train.trans, (train.joint_delta / unit)[..., None]], -1
            ).astype(np.float32)
        )
        kp = torch.from_numpy(train.keypoints)
        shape = torch.from_numpy(train.shape)
        self.mean, self.std = y.mean((0, 1)), y.std((0, 1)).clamp(min=1e-3)
        opt = torch.optim.Adam(self.model.parameters(), lr=config.lr)
        g = torch.Generator().manual_seed(config.seed)
        it = range(config.steps)
        if progress:
            from tqdm import tqdm

            it = tqdm(it, desc="regressor baseline", unit="step")
        self.losses = []
        for _ in it:
            idx = torch.randint(0, len(x), (config.batch_size,), generator=g)
            out = self.model(x[idx]) * self.std + self.mean
            k = self.hand.keypoints(
                out[..., :3],
                out[..., 3:48],
                out[..., 48:51],
                shape[idx, None].expand(-1, K, -1),
            )
            # keypoints in cm^2 (the scored quantity), parameters normalised: both near 1
            loss = ((k - kp[idx]) ** 2).sum(-1).mean() * 1e4 + (
                ((out - y[idx]) / self.std) ** 2
            ).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            self.losses.append(float(loss.detach()))
        self.model.eval()

    @torch.no_grad()
    def __call__(self, motions: MotionSet) -> MotionSet:
        """Predicted motions for the motions' instructions and objects."""
        x = _inputs(motions, sentence_embeddings(motions.instruction, self.encoder))
        out = self.model(x) * self.std + self.mean
        K = out.shape[1]
        shape = torch.from_numpy(np.asarray(motions.shape, np.float32))
        kp = self.hand.keypoints(
            out[..., :3], out[..., 3:48], out[..., 48:51], shape[:, None].expand(-1, K, -1)
        )
        unit = np.where(motions.revolute, 1.0, PRISMATIC_UNIT_M)[:, None]
        o = out.numpy()
        return motions.replace(
            kp.numpy(), o[..., 51] * unit, o[..., :3], o[..., 3:48], o[..., 48:51]
        )
