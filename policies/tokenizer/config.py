"""The tokenizer's configuration: codebooks, token variant, network sizes and loss weights."""

from __future__ import annotations

from dataclasses import dataclass, fields

from haoi_envs.config import JsonConfig, check_float, check_int
from haoi_envs.errors import check_choice
from policies.tokenizer.errors import TokenizerInputError

VARIANTS: dict[str, tuple[int, bool]] = {
    "gl": (0, False),
    "glr": (1, False),
    "glrj": (1, True),
    "glr2j": (2, True),
    "glr3j": (3, True),
    "single": (0, True),
}
"""Token variants: name -> (refinement tokens per frame, whether J is reconstructed).

``"glrj"`` is the paper's <g, l, r, j>; ``"gl"`` is <g, l>, ``"glr"`` <g, l, r>, ``"glr2j"``
<g, l, r x2, j> and ``"glr3j"`` <g, l, r x3, j> (residual quantisation of the refinement latent).
``"single"`` is the evaluation's single-codebook baseline (T2M-GPT-like): one token <s> per frame
codes the whole hand and J with one codebook, no hierarchy
(:class:`~policies.tokenizer.single_codebook.SingleCodebookModel`).
"""
SINGLE_VARIANT = "single"
"""The variant of one token per frame."""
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
whose hand is nearest the frame's, then the same for <r>. It costs about ``2 * search`` keypoint
decodes per frame; what it gains and costs per search size is measured in the README's Tokens
section."""


@dataclass(frozen=True)
class TokenizerConfig(JsonConfig):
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
            decoding), so a hand holding a moving part keeps one global configuration. The
            single variant has no <j> to take the frame from and codes the object frame.
        joint_axis_frame: <j> encodes J's value along the moved joint's axis (the one
            component J has: J = axis * value), a scalar, and D_j decodes that scalar back onto
            the axis. Off by default: on one dimension the <j> codebook clusters (fewer entries
            used on held-out frames; the README's Tokens section has the measured numbers).
            ``False``: the 3 values of J.
        anchor_translation: the hand's translation is encoded from the grasp anchor of the
            moved part (the mean centre of its grasp regions at rest, see
            :func:`~policies.tokenizer.frames.grasp_anchor`) instead of from the object origin,
            so the wrist positions of large objects (cabinet, dishwasher) spread less and are
            coded more finely (measured in the README's Tokens section).
        residual_encoder: the refinement encoder E_r also sees the coarse hand decoded from
            <g, l, j> (detached), so its tokens could encode what the coarse tokens missed. Off
            by default: its codebook can collapse (the encoder's output goes constant), and the
            refinement then stops helping (README, Tokens section).
        keypoint_input: the hand encoders also read the hand's 21 keypoints (63 values, in
            units of 10 cm, from the hand model with the mean shape): E_g those of the rigid
            hand M(R, 0, T), E_l those of the posed hand in its own frame, E_r those of
            M(R, P, T), all in the tokenised frame. Nearest latents are then nearer in keypoint
            space, which is what decoding is judged by (README, Tokens section). Configurations
            saved before this field existed load with it off (see :data:`LEGACY_DEFAULTS`).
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
        err = TokenizerInputError
        for name in ("codebook_size", "codebook_dim", "hidden_dim", "num_points",
                     "point_feature_dim", "dead_code_every"):  # fmt: skip
            check_int(name, getattr(self, name), 1, error=err)
        check_int("codebook_size", self.codebook_size, 2, error=err)
        check_int("num_layers", self.num_layers, 0, error=err)
        check_float("ema_decay", self.ema_decay, 0.0, 1.0, open_lo=True, error=err)
        if self.ema_decay == 1.0:
            raise err("ema_decay", f"must be in (0, 1), got {self.ema_decay}")
        for f in fields(self):
            if f.name.startswith("weight_") or f.name in ("beta", "dead_code_threshold"):
                check_float(f.name, getattr(self, f.name), 0.0, error=err)
        for name in ("length_unit_m", "joint_unit_rad", "joint_unit_m"):
            check_float(name, getattr(self, name), 0.0, open_lo=True, error=err)

    @property
    def num_refine(self) -> int:
        """Refinement tokens per frame (0 for ``"gl"``)."""
        return VARIANTS[self.variant][0]

    @property
    def has_joint(self) -> bool:
        """Whether J is reconstructed: by the joint token <j>, or by <s> of the single variant."""
        return VARIANTS[self.variant][1]

    @property
    def single(self) -> bool:
        """Whether one token <s> codes each frame (the ``"single"`` variant)."""
        return self.variant == SINGLE_VARIANT

    @property
    def token_names(self) -> tuple[str, ...]:
        """Names of the tokens of one frame in order, e.g. ``("g", "l", "r1", "j")``."""
        if self.single:
            return ("s",)
        names = ["g", "l", *[f"r{k + 1}" for k in range(self.num_refine)]]
        return (*names, "j") if self.has_joint else tuple(names)

    @property
    def codebook_names(self) -> tuple[str, ...]:
        """Names of the distinct codebooks (``("shared",)`` with a shared codebook)."""
        return ("shared",) if self.shared_codebook else self.token_names

    @classmethod
    def config_error(cls, what: str, message: str) -> Exception:
        return TokenizerInputError(what, message)

    @classmethod
    def legacy_defaults(cls) -> dict[str, object]:
        return dict(LEGACY_DEFAULTS)
