"""A generated motion ended on the stated amount (:func:`policies.lm.amount_constraint.stated_end`,
:func:`policies.lm.generated_sequence.anchored_joint`)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from haoi_envs.objects.registry import make_object
from policies.lm.amount_constraint import END_SNAP_TOLERANCES, stated_end
from policies.lm.generated_sequence import anchored_joint
from policies.lm.instruction import parse_instruction, tolerance


def test_the_nearest_stated_value_within_reach_is_the_end():
    five = math.radians(5.0)
    assert stated_end(0.70, (0.72,), "revolute") == 0.72
    assert stated_end(0.70, (0.10, 0.74), "revolute") == 0.74  # the nearer of two ways
    assert stated_end(0.70, (0.70 + END_SNAP_TOLERANCES * five + 1e-3,), "revolute") is None
    assert stated_end(0.10, (0.115,), "prismatic") == 0.115  # 1.5 cm: within 2 x 1 cm
    assert stated_end(0.10, (0.125,), "prismatic") is None
    assert stated_end(0.70, (), "revolute") is None


def test_a_decoded_joint_is_eased_onto_both_ends():
    decoded = np.array([0.40, 0.40, 0.45, 0.60, 0.80, 0.80])
    out = anchored_joint(decoded, 0.30, end=0.85)
    assert out.dtype == np.float32
    np.testing.assert_allclose(out[[0, 1]], 0.30, atol=1e-7)  # at rest: at the start
    np.testing.assert_allclose(out[-2:], 0.85, atol=1e-7)  # ends on the given end
    assert (np.diff(out) >= -1e-7).all()  # still monotonic
    # the end given as decoded: the start anchoring alone
    np.testing.assert_allclose(anchored_joint(decoded, 0.30, 0.80), anchored_joint(decoded, 0.30))
    # a joint that does not move is only shifted to the start
    np.testing.assert_allclose(anchored_joint(np.full(4, 0.5), 0.2, end=0.6), 0.2, atol=1e-7)
    # closing: a falling trajectory eased onto a lower end stays monotonic
    fall = anchored_joint(decoded[::-1], 0.85, end=0.35)
    assert fall[0] == pytest.approx(0.85) and fall[-1] == pytest.approx(0.35)
    assert (np.diff(fall) <= 1e-7).all()


def test_the_shared_anchoring_eases_each_joint_onto_its_end():
    """Per joint of a (T, J) trajectory: a moving one begins at its start and ends on its end;
    a still one is kept (or shifted to its start) and never moved to its end."""
    from haoi_envs.objects.start_anchor import anchored_to_start

    v = np.array([[0.1, 0.5], [0.2, 0.5], [0.4, 0.5]])
    out = anchored_to_start(v, start=[0.0, 0.3], end=[0.5, 0.9])
    np.testing.assert_allclose(
        out[:, 0], [0.0, 0.2 - 0.1 * 2 / 3 + 0.1 / 3, 0.5]
    )  # start's offset out, end's in
    np.testing.assert_allclose(out[:, 1], 0.5)  # still: as recorded, the end ignored
    shifted = anchored_to_start(v, start=[0.0, 0.3], shift_still=True, end=[0.5, 0.9])
    np.testing.assert_allclose(shifted[:, 1], 0.3)
    np.testing.assert_allclose(
        anchored_to_start(v, [0.0, 0.3], end=v[-1]), anchored_to_start(v, [0.0, 0.3])
    )


def test_a_generated_motion_ends_on_the_stated_amount():
    """With ``keep_end`` (the default) a proposal's joint ends on the amount the instruction
    states; without it where its last <j> decodes (within the rule's tolerance of it). The
    tokens and the start are the same either way."""
    from policies.lm.policy import TokenPolicy

    policy = TokenPolicy.load("policies/defaults/models/lm")
    obj = make_object("laptop", 10)
    text = "Open the laptop's screen by 40 degrees."
    lo, hi = (float(v) for v in obj.joint_ranges[0])
    q0 = np.array([lo + 0.2])
    (target,) = parse_instruction(text).targets(float(q0[0]), lo, hi)
    tol = tolerance("revolute")
    snapped = 0
    for seed in range(3):
        (on,) = policy.propose(text, obj, joint=0, seed=seed, q_start=q0)
        (off,) = policy.propose(text, obj, joint=0, seed=seed, q_start=q0, keep_end=False)
        a, b = on.as_dict(), off.as_dict()
        assert torch.equal(on.tokens, off.tokens)
        assert a["object_q"][0, 0] == pytest.approx(q0[0], abs=1e-6)
        assert b["object_q"][0, 0] == pytest.approx(q0[0], abs=1e-6)
        assert a["object_q"][-1, 0] == pytest.approx(target, abs=1e-5)
        assert abs(b["object_q"][-1, 0] - target) <= tol + 1e-5  # the <j> rule's band
        snapped += int(abs(b["object_q"][-1, 0] - target) > 1e-3)
        # the wrist is carried with the part as planned, so it differs where the end moved
        if abs(b["object_q"][-1, 0] - target) > 1e-3:
            assert np.abs(a["hand_trans"][-1] - b["hand_trans"][-1]).max() > 1e-4
    assert snapped >= 1  # the decoded end was off the amount, so the rule changed something
    # no amount stated: the end is the decoded one
    free = "Open the laptop's screen."
    (c,) = policy.propose(free, obj, joint=0, seed=0, q_start=q0)
    (d,) = policy.propose(free, obj, joint=0, seed=0, q_start=q0, keep_end=False)
    np.testing.assert_array_equal(c.as_dict()["object_q"], d.as_dict()["object_q"])
