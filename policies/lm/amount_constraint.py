"""The amount an instruction states, kept when the joint's tokens are decoded.

Each <j> entry decodes to one joint value (the tokenizer's <j> branch reads the joint value
alone), so the decoder can read the stated amount the way it reads the grammar.
:func:`amount_constraint` decodes every <j> entry once for the moved joint (:func:`joint_values`)
and returns a :class:`JointAmount` rule for :func:`policies.lm.generate.generate`:

- every <j> stays between the start and the instructed value, widened by the success tolerance
  (5 degrees, 1 cm): the joint neither goes the wrong way nor overshoots;
- the output may close (``<HO>``) only once its last <j> is within the tolerance of the
  instructed value; where the model would close it before (``<HO>`` holds at least half the
  step's probability), the next frame's <j> must be within the tolerance and the output closes
  after it; the last frame the length bound allows must be within it too.

An instruction with no amount, or a joint no <j> entry brings within the tolerance of its
target, leaves the decoding free. ``benchmarks/bench_lm.py`` prints the amounts and the physics
check's pass rates with the rule and without it (``keep_amount=False``).

The rule brings the last <j> within the tolerance of the amount, not onto it: a <j> entry is a
codebook's value decoded with a probe frame's other tokens (:func:`joint_values`), so the
output's own decode lands a little elsewhere, and a hinge's physics tolerance is the same 5
degrees: a motion planned to end 4 degrees off ends outside it about as often as not.
:func:`stated_end` gives the value a decoded motion is to end on, and
:func:`policies.lm.generated_sequence.anchored_joint` eases the carried motion onto it, as it
eases the start onto the object's start state (``keep_end=False``: the end as decoded).
"""

from __future__ import annotations

import numpy as np
import torch

from policies.lm.constraint import DecodeConstraint, every_entry
from policies.lm.vocab import HO_ID, Vocabulary


def joint_values(tokenizer, vocab: Vocabulary, obj, joint: int, probe: torch.Tensor) -> np.ndarray:
    """(k,) the moved joint's value (rad or m, within its range) each <j> entry decodes to.

    Args:
        tokenizer: the frozen :class:`~policies.tokenizer.Tokenizer`.
        vocab: the language model's vocabulary (it must have a ``j`` column).
        obj: the articulated object.
        joint: the moved joint.
        probe: (columns,) tokens of a frame; its other columns complete each decoded <j>.
    """
    col = vocab.token_names.index("j")
    k = vocab.codebook_size
    rows = every_entry(probe, col, k)
    with torch.no_grad():
        jv = tokenizer.decode(rows, obj, joint=joint).joint_vec
    axis = np.asarray(obj.joint_axis_world(joint, None), dtype=np.float64)
    lo, hi = (float(v) for v in obj.joint_ranges[joint])
    return np.clip(jv.numpy().astype(np.float64) @ (axis / np.linalg.norm(axis)), lo, hi)


END_SNAP_TOLERANCES = 2.0
"""A decoded end this many of the rule's tolerances (5 degrees, 1 cm) or nearer a stated value
is moved onto it (:func:`stated_end`); a farther one is kept."""


def stated_end(end: float, targets, joint_type: str) -> float | None:
    """The stated value a decoded motion ending at ``end`` is to end on: the nearest of
    ``targets`` within :data:`END_SNAP_TOLERANCES` tolerances of it, else ``None``.

    Args:
        end: the decoded motion's last joint value, rad or m.
        targets: the values the instruction's amount means (:attr:`JointAmount.targets`).
        joint_type: ``"revolute"`` or ``"prismatic"`` (the tolerance's unit).
    """
    from policies.lm.instruction import tolerance

    values = [float(t) for t in targets]
    if not values:
        return None
    nearest = min(values, key=lambda t: abs(t - end))
    return nearest if abs(nearest - end) <= END_SNAP_TOLERANCES * tolerance(joint_type) else None


class JointAmount(DecodeConstraint):
    """The <j> tokens kept on the way from ``start`` to the instructed value.

    An instruction that can mean either way ("push it by 40 degrees" where both fit) gives two
    targets; each output keeps to both until its <j> has left the start by more than the
    tolerance, and to the target on that side from then on.

    Args:
        values: (k,) joint value of each <j> entry (rad or m; :func:`joint_values`).
        vocab: the language model's vocabulary.
        start: the joint's value at the start.
        targets: the instructed values (one, or one each way).
        tolerance: the success tolerance (rad or m).
        max_frames: the output's length bound (frames).
    """

    def __init__(
        self,
        values: np.ndarray,
        vocab: Vocabulary,
        start: float,
        targets: tuple[float, ...] | list[float],
        tolerance: float,
        max_frames: int,
    ):
        if not len(targets):
            raise ValueError("JointAmount needs at least one target")
        self.column = vocab.token_names.index("j")
        self.columns = vocab.columns
        self.max_frames = int(max_frames)
        self.start, self.tolerance = float(start), float(tolerance)
        self.closing: torch.Tensor | None = None  # (B,) rows the model would have closed
        self.targets = torch.tensor([float(t) for t in targets], dtype=torch.float64)  # (n,)
        v = torch.as_tensor(np.asarray(values, dtype=np.float64))
        off, k = vocab.offset(self.column), vocab.codebook_size
        self.values = torch.full((vocab.size,), float("nan"), dtype=torch.float64)
        self.values[off : off + k] = v
        n = len(self.targets)
        self.band = torch.zeros(n, vocab.size, dtype=torch.bool)
        self.near = torch.zeros(n, vocab.size, dtype=torch.bool)
        for i, t in enumerate(self.targets.tolist()):
            lo, hi = min(start, t) - tolerance, max(start, t) + tolerance
            self.band[i, off : off + k] = (v >= lo) & (v <= hi)
            self.near[i, off : off + k] = (v - t).abs() <= tolerance

    @property
    def reachable(self) -> bool:
        """Whether every target has a <j> entry within the tolerance of it."""
        return bool(self.near.any(1).all())

    def _committed(self, output: torch.Tensor, position: int) -> torch.Tensor:
        """(B, n) bool: the targets each row still keeps to (both until its last <j> leaves the
        start by more than the tolerance toward one)."""
        B = output.shape[0]
        keep = torch.ones(B, len(self.targets), dtype=torch.bool)
        frame = position // self.columns
        if frame == 0 or len(self.targets) == 1:
            return keep
        last = self.values[output[:, (frame - 1) * self.columns + self.column].cpu()]  # (B,)
        way = torch.sign(self.targets - self.start)  # (n,)
        gone = (last[:, None] - self.start) * way[None] > self.tolerance  # (B, n)
        return torch.where(gone.any(1, keepdim=True), gone, keep)

    def restrict(
        self, position: int, output: torch.Tensor, allowed: torch.Tensor, logits: torch.Tensor
    ) -> torch.Tensor | None:
        frame, col = divmod(position, self.columns)
        if position == 0:
            self.closing = torch.zeros(allowed.shape[0], dtype=torch.bool)
        assert self.closing is not None, "a generation starts at position 0"
        if col == self.column:
            keep = self._committed(output, position)  # (B, n)
            band = (keep[:, :, None] & self.band[None]).any(1)
            near = (keep[:, :, None] & self.near[None]).any(1)
            if frame >= self.max_frames - 1:
                return near
            return torch.where(self.closing[:, None], near, band)
        if col == 0 and frame > 0:  # a frame may start or the output close: close only there
            last = output[:, position - self.columns + self.column].cpu()
            there = self.near[:, last].any(0)  # (B,)
            z = logits.float().cpu().masked_fill(~allowed.cpu(), float("-inf"))
            would = torch.softmax(z, -1)[:, HO_ID] >= 0.5
            done = self.closing & there  # the frame the model was made to add reached it
            self.closing = self.closing | (would & ~there)
            m = torch.ones(allowed.shape, dtype=torch.bool)
            m[:, HO_ID] = there
            m[done] = False
            m[done, HO_ID] = True
            return m
        return None


def amount_constraint(
    tokenizer,
    vocab: Vocabulary,
    obj,
    joint: int,
    q0: np.ndarray,
    instruction: str,
    probe: torch.Tensor,
    max_frames: int,
) -> JointAmount | None:
    """The :class:`JointAmount` rule of an instruction, or ``None`` when it states no amount,
    the tokenizer has no <j>, or a target no <j> entry reaches.

    Args:
        tokenizer: the frozen tokenizer.
        vocab: the language model's vocabulary.
        obj: the articulated object.
        joint: the moved joint.
        q0: (J,) the object's joint values at the start.
        instruction: the instruction (its amount: :meth:`InstructionFacts.targets
            <policies.lm.instruction.InstructionFacts.targets>`).
        probe: (columns,) tokens of a frame at the start state.
        max_frames: the output's length bound (frames).
    """
    from policies.lm.instruction import parse_instruction, tolerance

    if "j" not in vocab.token_names:
        return None
    lo, hi = (float(v) for v in obj.joint_ranges[joint])
    start = float(q0[joint])
    targets = parse_instruction(instruction).targets(start, lo, hi)
    if not targets:
        return None
    values = joint_values(tokenizer, vocab, obj, joint, probe)
    rule = JointAmount(values, vocab, start, targets, tolerance(obj.joints[joint].type), max_frames)
    return rule if rule.reachable else None
