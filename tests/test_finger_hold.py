"""The fingers held at the grasp (:mod:`policies.lm.finger_hold`)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from haoi_envs.objects.registry import make_object
from policies.lm.errors import LMInputError
from policies.lm.finger_hold import hold_fingers


def test_the_fingers_are_held_from_the_grasp_frame_on():
    pose = np.random.default_rng(0).normal(size=(12, 45)).astype(np.float32)
    held = hold_fingers(pose, 4)
    assert held.shape == (12, 45) and held.dtype == np.float32
    np.testing.assert_array_equal(held[:4], pose[:4])  # before the grasp: as given
    np.testing.assert_array_equal(held[4:], np.repeat(pose[4:5], 8, 0))
    np.testing.assert_array_equal(hold_fingers(pose)[7], pose[0])
    assert not np.array_equal(pose[5], pose[4])  # the input is left alone
    last = hold_fingers(pose, 11)  # held from the last frame: nothing before it changes
    np.testing.assert_array_equal(last, pose)
    assert not np.array_equal(hold_fingers(pose, 10)[11], pose[11])


@pytest.mark.parametrize(
    ("pose", "start", "match"),
    [
        (np.zeros((5, 48)), 0, "45"),
        (np.zeros(45), 0, "45"),
        (np.zeros((5, 45)), 5, "outside the 5 frames"),
        (np.zeros((5, 45)), -1, "outside"),
    ],
)
def test_bad_input_is_named(pose, start, match):
    with pytest.raises(LMInputError, match=match):
        hold_fingers(pose, start)


def test_a_generated_motion_keeps_its_grasp_fingers():
    """With the hold (the default) a proposal's fingers are its grasp keyframe's in every frame;
    without it they are every keyframe's own. The tokens, the wrist and the joint values are the
    same either way."""
    from policies.lm.policy import TokenPolicy

    policy = TokenPolicy.load("policies/defaults/models/lm")
    obj = make_object("laptop", 10)
    text = "Open the laptop's screen by 40 degrees."
    wandered = 0
    for seed in range(3):
        (held,) = policy.propose(text, obj, joint=0, seed=seed)
        (free,) = policy.propose(text, obj, joint=0, seed=seed, keep_fingers=False)
        a, b = held.as_dict(), free.as_dict()
        assert torch.equal(held.tokens, free.tokens)
        for key in ("hand_rot", "hand_trans", "object_q"):
            np.testing.assert_array_equal(a[key], b[key])
        T = len(b["hand_pose"])
        np.testing.assert_array_equal(a["hand_pose"], np.repeat(b["hand_pose"][:1], T, 0))
        # the simulator's finger hinges follow: every frame's are the first frame's
        hinges = a["hand_qpos"][:, 6:]
        np.testing.assert_allclose(hinges, np.repeat(hinges[:1], T, 0), atol=1e-6)
        wandered += int(np.abs(b["hand_pose"] - b["hand_pose"][:1]).max() > 1e-3)
    assert wandered >= 1  # the decoded fingers do move, so the hold changed something
    # Not carried (``follow=False``): neither the hold nor the end on the amount applies.
    (a,) = policy.propose(text, obj, joint=0, seed=0, follow=False)
    (b,) = policy.propose(
        text, obj, joint=0, seed=0, follow=False, keep_fingers=False, keep_end=False
    )
    for key in ("hand_pose", "object_q", "hand_trans"):
        np.testing.assert_array_equal(a.as_dict()[key], b.as_dict()[key])
    assert np.abs(a.as_dict()["hand_pose"] - a.as_dict()["hand_pose"][:1]).max() > 0
    # A completion is not carried either: its fingers are its keyframes' own.
    (p,) = policy.propose(text, obj, "prediction", context=held.as_dict(), joint=0, seed=0)
    (q,) = policy.propose(
        text, obj, "prediction", context=held.as_dict(), joint=0, seed=0, keep_fingers=False
    )
    np.testing.assert_array_equal(p.as_dict()["hand_pose"], q.as_dict()["hand_pose"])
