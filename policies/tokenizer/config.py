"""The tokenizer's configuration: codebooks, token variant, network sizes and loss weights."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields

from haoi_envs.errors import check_choice
from policies.tokenizer.errors import TokenizerInputError

VARIANTS: dict[str, tuple[int, bool]] = {
    "gl": (0, False),
    "glr": (1, False),
    "glrj": (1, True),
    "glr2j": (2, True),
    "glr3j": (3, True),
}
"""Token variants: name -> (refinement tokens per frame, whether the joint token is present).

``"glrj"`` is the paper's <g, l, r, j>; ``"gl"`` is <g, l>, ``"glr"`` <g, l, r>, ``"glr2j"``
<g, l, r x2, j> and ``"glr3j"`` <g, l, r x3, j> (residual quantisation of the refinement latent).
"""
DEFAULT_VARIANT = "glrj"
PAPER_CODEBOOK_SIZES: tuple[int, ...] = (512, 1024, 2048)
"""Codebook sizes of the paper's ablation (1024 is the default); any size >= 2 is accepted."""
PAPER_CODEBOOK_DIMS: tuple[int, ...] = (256, 512, 1024)
"""Codebook dimensions of the paper's ablation (512 is the default)."""
CONFIG_FILE = "tokenizer_config.json"
LEGACY_DEFAULTS: dict[str, object] = {"keypoint_input": False}
"""Values of fields a saved configuration may lack because it predates them: what the model it
describes was built with (a field missing from a file means the older behaviour)."""
DEFAULT_SEARCH = 8
"""Candidates per searched token of ``Tokenizer.encode`` (``TokenizerModel.encode`` searches
nothing by default): the encoder decodes the 8 <g> entries nearest its latent and keeps the one
whose hand is nearest the frame's, then the same for <r>. On the 96,800 held-out frames of the
280-instance build, the default model trained 14,000 steps reconstructs at 6.94 mm with the
nearest entries and at 4.80 mm with this search. Encoding (paper configuration, 2 CPU cores,
8,192 frames) runs at about 3,000 frames/s with it against about 17,000-20,000 without; on
8,192 held-out frames a search of 2, 3 or 4 gives 5.68, 5.25 or 5.06 mm at 6,900, 6,000 or
4,500 frames/s."""


@dataclass(frozen=True)
class TokenizerConfig:
    """Architecture and objective of the hierarchical VQ-VAE tokenizer <g, l, r, j>.

    Defaults follow the paper (four codebooks of 1024 x 512, 2048 object points, every loss
    weight 1.0). The paper trains with lr 2e-5 at batch 128 (see ``TrainConfig``); the short CPU
    runs of this repository use lr 1e-3, because 2e-5 barely moves the model in a few thousand
    steps.

    Mesh-space losses are mean squared vertex distances measured in ``length_unit_m`` (default
    centimetres, so a 1 cm error costs 1.0 and the reconstruction terms are on the scale of the
    commitment terms); the paper does not state its unit.

    Attributes:
        variant: token variant, one of :data:`VARIANTS`.
        codebook_size: entries K per codebook.
        codebook_dim: entry dimension d.
        shared_codebook: one codebook for every branch (token ids share one vocabulary).
        ema: codebooks updated by exponential moving averages instead of gradients.
        ema_decay: EMA decay of the codebook statistics and of the usage counts.
        dead_code_threshold: an entry whose EMA usage (assignments per step) is below this is
            re-initialised from the current batch's encoder outputs (0 disables the reset).
        dead_code_every: steps between dead-code checks (the first training step always
            checks, which initialises the codebook from data).
        articulated_frame: with <j>, tokenise the hand in the moved part's rest frame (the joint
            motion of the true J undone before encoding, that of the decoded J applied after
            decoding), so a hand holding a moving part keeps one global configuration.
        joint_axis_frame: <j> encodes J's value along the moved joint's axis (the one
            component J has: J = axis * value), a scalar, and D_j decodes that scalar back onto
            the axis. Off by default: on one dimension the <j> codebook clusters (in 1000-step
            runs on the 280-instance build, held-out <j> coverage 0.14 against 0.25 with the 3
            values, for a 0.6 mm lower keypoint error). ``False``: the 3 values of J.
        anchor_translation: the hand's translation is encoded from the grasp anchor of the
            moved part (the mean centre of its grasp regions at rest, see
            :func:`~policies.tokenizer.frames.grasp_anchor`) instead of from the object origin.
            On the 280-instance build's held-out frames this halves the spread of cabinet and
            dishwasher wrist positions (0.22 -> 0.13 m); held-out keypoint error after 1000
            steps fell from 26.5 to 14.5 mm (with the dead-code placement of the same change).
        residual_encoder: the refinement encoder E_r also sees the coarse hand decoded from
            <g, l, j> (detached), so its tokens could encode what the coarse tokens missed. Off
            by default: in a 3,000-step run on the 280-instance build its codebook collapsed to
            7 entries (the encoder's output went constant) and the refinement stopped helping.
        keypoint_input: the hand encoders also read the hand's 21 keypoints (63 values, in
            units of 10 cm, from the hand model with the mean shape): E_g those of the rigid
            hand M(R, 0, T), E_l those of the posed hand in its own frame, E_r those of
            M(R, P, T), all in the tokenised frame. Nearest latents are then nearer in keypoint
            space, which is what decoding is judged by. In 1000-step runs on the 280-instance
            build, held-out keypoint error 10.43 mm against 12.84 (7.64 against 10.42 with the
            encoder's search of 8) and <r> coverage 0.69 against 0.32; trained 14,000 steps,
            6.94 mm against 8.94 (4.80 against 6.20 with the search) on all 96,800 held-out
            frames. Configurations saved before this field existed load with it off (see
            :data:`LEGACY_DEFAULTS`).
        latent_norm: end every encoder with a LayerNorm without affine parameters, so the
            latents keep a fixed scale and cannot drift away from the codebook (without it the
            codebooks collapse to a handful of entries in short runs).
        beta: commitment weight beta (the encoder term of each codebook's loss).
        hidden_dim: width of the encoder and decoder MLPs.
        num_layers: hidden layers of each encoder and decoder MLP.
        num_points: object points fed to the point encoder.
        point_feature_dim: object feature width from the point encoder.
        weight_global: lambda_g of M(R, 0, T).
        weight_local: lambda_l of M(R, P, T) from the coarse and local branches.
        weight_refine: lambda_r of the residual-composed hand.
        weight_penetration: lambda_pen.
        weight_joint: lambda_joint.
        weight_commit: weight of the summed commitment losses.
        length_unit_m: unit of the mesh-space losses, metres.
        joint_unit_rad: unit of revolute J errors in the joint loss, rad (default 3 degrees).
        joint_unit_m: unit of prismatic J errors in the joint loss, m (default 6 mm: with the
            3 degrees, three times the benchmark's tolerances, so both joint types weigh alike).
    """

    variant: str = DEFAULT_VARIANT
    codebook_size: int = 1024
    codebook_dim: int = 512
    shared_codebook: bool = False
    ema: bool = False
    ema_decay: float = 0.99
    dead_code_threshold: float = 0.01
    dead_code_every: int = 20
    articulated_frame: bool = True
    joint_axis_frame: bool = False
    anchor_translation: bool = True
    residual_encoder: bool = False
    keypoint_input: bool = True
    latent_norm: bool = True
    beta: float = 0.25
    hidden_dim: int = 512
    num_layers: int = 2
    num_points: int = 2048
    point_feature_dim: int = 256
    weight_global: float = 1.0
    weight_local: float = 1.0
    weight_refine: float = 1.0
    weight_penetration: float = 1.0
    weight_joint: float = 1.0
    weight_commit: float = 1.0
    length_unit_m: float = 0.01
    joint_unit_rad: float = 0.05236
    joint_unit_m: float = 0.006

    def __post_init__(self) -> None:
        check_choice("token variant", self.variant, VARIANTS)
        for name in ("codebook_size", "codebook_dim", "hidden_dim", "num_points",
                     "point_feature_dim", "dead_code_every"):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise TokenizerInputError(name, f"must be a positive integer, got {v!r}")
        if self.codebook_size < 2:
            raise TokenizerInputError("codebook_size", f"must be >= 2, got {self.codebook_size}")
        if isinstance(self.num_layers, bool) or not isinstance(self.num_layers, int):
            raise TokenizerInputError("num_layers", f"must be an integer, got {self.num_layers!r}")
        if self.num_layers < 0:
            raise TokenizerInputError("num_layers", f"must be >= 0, got {self.num_layers}")
        if not 0.0 < self.ema_decay < 1.0:
            raise TokenizerInputError("ema_decay", f"must be in (0, 1), got {self.ema_decay}")
        for f in fields(self):
            if f.name.startswith("weight_") or f.name in ("beta", "dead_code_threshold"):
                v = getattr(self, f.name)
                if not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                    raise TokenizerInputError(f.name, f"must be a finite number >= 0, got {v!r}")
        for name in ("length_unit_m", "joint_unit_rad", "joint_unit_m"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or not v > 0:
                raise TokenizerInputError(name, f"must be a finite number > 0, got {v!r}")

    @property
    def num_refine(self) -> int:
        """Refinement tokens per frame (0 for ``"gl"``)."""
        return VARIANTS[self.variant][0]

    @property
    def has_joint(self) -> bool:
        """Whether the joint token <j> is present (and J is reconstructed)."""
        return VARIANTS[self.variant][1]

    @property
    def token_names(self) -> tuple[str, ...]:
        """Names of the tokens of one frame in order, e.g. ``("g", "l", "r1", "j")``."""
        names = ["g", "l", *[f"r{k + 1}" for k in range(self.num_refine)]]
        return (*names, "j") if self.has_joint else tuple(names)

    @property
    def codebook_names(self) -> tuple[str, ...]:
        """Names of the distinct codebooks (``("shared",)`` with a shared codebook)."""
        return ("shared",) if self.shared_codebook else self.token_names

    def to_json(self) -> str:
        """The configuration as a JSON object (sorted keys)."""
        return json.dumps(asdict(self), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict) -> TokenizerConfig:
        """Rebuilds a configuration, refusing unknown keys.

        Raises:
            TokenizerInputError: not a dict, unknown keys or invalid values.
        """
        if not isinstance(d, dict):
            raise TokenizerInputError("config", f"must be a JSON object, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        extra = sorted(set(d) - known)
        if extra:
            raise TokenizerInputError("config", f"unknown keys {extra}; valid: {sorted(known)}")
        return cls(**{**LEGACY_DEFAULTS, **d})

    @classmethod
    def from_json(cls, text: str) -> TokenizerConfig:
        """Parses :meth:`to_json` output.

        Raises:
            TokenizerInputError: not JSON, unknown keys or invalid values.
        """
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise TokenizerInputError("config", f"is not valid JSON ({e})") from None
        return cls.from_dict(d)
