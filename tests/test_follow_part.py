"""The wrist carried with the moved part (:mod:`policies.lm.follow_part`)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from haoi_envs.objects.registry import make_object
from policies.lm.errors import LMInputError
from policies.lm.follow_part import follow_part


def _wrist_in_part(rot, trans, obj, part, q) -> np.ndarray:
    """(T, 4, 4) the wrist's pose in the part's frame at each frame's joint values."""
    out = []
    for r, t, qq in zip(rot, trans, q, strict=True):
        w = np.eye(4)
        w[:3, :3], w[:3, 3] = Rotation.from_rotvec(r).as_matrix(), t
        out.append(np.linalg.inv(obj.part_pose(part, qq)) @ w)
    return np.stack(out)


def _motion(obj, j, T=12, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = (float(v) for v in obj.joint_ranges[j])
    q = np.repeat(np.asarray(obj.joint_ranges)[:, :1].T, T, 0).astype(np.float64)
    q[:, j] = np.linspace(lo + 0.1 * (hi - lo), lo + 0.7 * (hi - lo), T)
    rot = rng.normal(0, 0.5, (T, 3))  # a wrist that wanders as decoded motions do
    trans = rng.normal(0, 0.05, (T, 3)) + np.array([0.1, 0.0, 0.2])
    return rot, trans, q


@pytest.mark.parametrize(
    ("category", "instance", "kind"), [("laptop", 0, "revolute"), ("dishwasher", 1, "prismatic")]
)
def test_the_wrist_keeps_its_place_on_the_part(category, instance, kind):
    obj = make_object(category, instance)  # odd instances: the prismatic variant
    j = next(k for k, spec in enumerate(obj.joints) if spec.type == kind)
    rot, trans, q = _motion(obj, j)
    part = obj.joints[j].part
    start = 3
    new_rot, new_trans = follow_part(rot, trans, obj, j, q, start)
    assert new_rot.shape == (12, 3) and new_trans.dtype == np.float32
    # Frames before the start are kept; from it on the wrist sits where it sat on the part.
    np.testing.assert_allclose(new_rot[:start], rot[:start], atol=1e-6)
    np.testing.assert_allclose(new_trans[:start], trans[:start], atol=1e-6)
    rel = _wrist_in_part(new_rot.astype(np.float64), new_trans, obj, part, q)
    np.testing.assert_allclose(
        rel[start:], np.repeat(rel[start : start + 1], 12 - start, 0), atol=1e-5
    )
    # As decoded, it did not.
    raw = _wrist_in_part(rot, trans, obj, part, q)
    assert np.abs(raw[start + 1 :] - raw[start]).max() > 0.01
    if kind == "prismatic":  # slid along the axis by the joint's change, never turned
        axis = obj.joint_axis_world(j, q[start])
        moved = new_trans[-1] - trans[start]
        np.testing.assert_allclose(moved, axis * (q[-1, j] - q[start, j]), atol=1e-6)
        np.testing.assert_allclose(
            new_rot[start:], np.repeat(rot[start : start + 1], 12 - start, 0), atol=1e-6
        )


def test_a_still_joint_keeps_the_start_frame_wrist():
    obj = make_object("laptop", 0)
    rot, trans, q = _motion(obj, 0)
    q[:, 0] = q[0, 0]
    new_rot, new_trans = follow_part(rot, trans, obj, 0, q)
    np.testing.assert_allclose(new_trans, np.repeat(trans[:1], 12, 0), atol=1e-6)
    got = Rotation.from_rotvec(new_rot) * Rotation.from_rotvec(rot[0]).inv()
    assert np.abs(got.magnitude()).max() < 1e-5


def test_mismatched_motions_are_refused():
    obj = make_object("laptop", 0)
    rot, trans, q = _motion(obj, 0)
    with pytest.raises(LMInputError, match=r"\(T, J\)"):
        follow_part(rot, trans, obj, 0, q[:-1])
    with pytest.raises(LMInputError, match="outside"):
        follow_part(rot, trans, obj, 0, q, start=12)


def test_generated_runs_are_the_gaps_between_known_keyframes():
    from policies.lm.join_known import generated_runs

    known = np.array([1, 1, 0, 0, 1, 0, 1, 0, 0], dtype=bool)
    assert generated_runs(known) == [(2, 4), (5, 6), (7, 9)]
    assert generated_runs(np.ones(3, bool)) == [] and generated_runs(np.zeros(2, bool)) == [(0, 2)]


def _data_like(obj, j, K=12):
    """A motion as the dataset's: the wrist carried with the part, the fingers still."""
    rot, trans, q = _motion(obj, j, K)
    rot[:], trans[:] = rot[0], trans[0]
    rot, trans = follow_part(rot, trans, obj, j, q)
    pose = np.tile(np.linspace(0.0, 0.4, 45), (K, 1))
    return rot.astype(np.float64), pose, trans.astype(np.float64), q


@pytest.mark.parametrize("task", ["prediction", "interpolation"])
def test_a_completion_is_joined_to_its_known_frames(task):
    from policies.lm.join_known import KnownFrames, join_known

    obj = make_object("laptop", 0)
    rot, pose, trans, q = _data_like(obj, 0)
    known = np.ones(12, dtype=bool)
    known[3:12] = False
    if task == "interpolation":
        known[3:8] = False
        known[8:] = True
    # The decode: the real motion off by a wandering wrist and a finger offset, the joint right.
    rng = np.random.default_rng(1)
    d_rot = rot + rng.normal(0, 0.2, rot.shape)
    d_trans = trans + rng.normal(0, 0.02, trans.shape)
    d_pose = pose + 0.1
    frames = KnownFrames(rot, pose, trans, known)
    j_rot, j_pose, j_trans, j_value = join_known(d_rot, d_pose, d_trans, q, obj, 0, frames)
    np.testing.assert_array_equal(j_value, q[:, 0])  # no known values: the decoded ones
    # Known keyframes are the context's; the generated ones recover the real motion, because
    # the real wrist rides the part and the decoded joint is right.
    np.testing.assert_allclose(j_trans, trans, atol=1e-5)
    np.testing.assert_allclose(j_pose, pose, atol=1e-5)
    got = Rotation.from_rotvec(j_rot) * Rotation.from_rotvec(rot).inv()
    assert got.magnitude().max() < 1e-4
    with pytest.raises(LMInputError, match="keyframes"):
        join_known(d_rot[:-1], d_pose, d_trans, q, obj, 0, frames)


def test_an_interpolation_gap_meets_the_frame_after_it():
    from policies.lm.join_known import KnownFrames, join_known

    obj = make_object("laptop", 0)
    rot, pose, trans, q = _data_like(obj, 0)
    known = np.ones(12, dtype=bool)
    known[4:8] = False
    real_trans = trans.copy()
    real_trans[8:] += np.array([0.03, 0.0, 0.0])  # the suffix is 3 cm off the part's path
    frames = KnownFrames(rot, pose, real_trans, known)
    _, _, j_trans, _ = join_known(rot, pose, trans, q, obj, 0, frames)
    off = j_trans - trans  # the miss is blended in over the gap: 1/5, 2/5, ... of it
    np.testing.assert_allclose(off[4:8, 0], 0.03 * np.arange(1, 5) / 5, atol=1e-5)
    np.testing.assert_allclose(j_trans[8:], real_trans[8:], atol=1e-6)


def test_the_joint_values_of_a_gap_meet_the_known_ones():
    from policies.lm.join_known import KnownFrames, join_known

    obj = make_object("laptop", 0)
    rot, pose, trans, q = _data_like(obj, 0)
    known = np.ones(12, dtype=bool)
    known[4:8] = False
    decoded = q.copy()
    decoded[:, 0] += 0.1  # the decode reads the joint 0.1 rad high everywhere
    frames = KnownFrames(rot, pose, trans, known, q[:, 0])
    j_rot, _, j_trans, value = join_known(rot, pose, trans, decoded, obj, 0, frames)
    np.testing.assert_allclose(value, q[:, 0], atol=1e-9)  # shifted back in the gap
    np.testing.assert_allclose(j_trans, trans, atol=1e-5)  # and the wrist rides the real part


@pytest.mark.parametrize(("category", "instance"), [("laptop", 0), ("dishwasher", 1)])
def test_a_wrist_decoded_at_another_joint_value_is_moved_to_the_part(category, instance):
    """``q_ref``: the start frame's wrist was placed against the part at ``q_ref``; carried,
    it keeps that place on the part at the frames' own joint values, the start frame included."""
    obj = make_object(category, instance)
    j = 0
    rot, trans, q = _motion(obj, j)
    part = obj.joints[j].part
    q_ref = float(q[0, j]) + 0.05
    at_ref = q[0].copy()
    at_ref[j] = q_ref
    w = np.eye(4)
    w[:3, :3], w[:3, 3] = Rotation.from_rotvec(rot[0]).as_matrix(), trans[0]
    placed = np.linalg.inv(obj.part_pose(part, at_ref)) @ w  # the decoded place on the part
    new_rot, new_trans = follow_part(rot, trans, obj, j, q, 0, q_ref=q_ref)
    rel = _wrist_in_part(new_rot.astype(np.float64), new_trans, obj, part, q)
    np.testing.assert_allclose(rel, np.repeat(placed[None], len(q), 0), atol=1e-5)
    assert np.abs(new_trans[0] - trans[0]).max() > 1e-3  # the start frame moved with the part


def test_a_decoded_joint_is_anchored_to_the_start_and_keeps_its_end():
    from policies.lm.generated_sequence import anchored_joint

    decoded = np.array([0.40, 0.40, 0.45, 0.60, 0.80, 0.80])
    out = anchored_joint(decoded, 0.30)
    assert out.dtype == np.float32
    np.testing.assert_allclose(out[[0, 1]], 0.30, atol=1e-7)  # at rest: at the start
    np.testing.assert_allclose(out[-2:], 0.80, atol=1e-7)  # the decoded end (the amount)
    assert (np.diff(out) >= -1e-7).all()  # still monotonic
    np.testing.assert_allclose(anchored_joint(np.full(4, 0.5), 0.2), 0.2, atol=1e-7)  # shifted


def test_generated_motions_start_where_the_object_is():
    """A proposal's first ``object_q`` row is the start it was asked from, not the decoded
    codebook value, and its wrist is carried to the part there."""
    from policies.lm.policy import TokenPolicy

    policy = TokenPolicy.load("policies/defaults/models/lm")
    obj = make_object("scissors", 12)
    q0 = np.array([0.3])
    (seq,) = policy.propose("Open the scissors by 20 degrees.", obj, q_start=q0, seed=0,
                            sampling=policy_greedy())  # fmt: skip
    d = seq.as_dict()
    np.testing.assert_allclose(d["object_q"][0], q0, atol=1e-6)
    (free,) = policy.propose("Open the scissors by 20 degrees.", obj, q_start=q0, seed=0,
                             sampling=policy_greedy(), follow=False)  # fmt: skip
    f = free.as_dict()
    assert abs(f["object_q"][0, 0] - q0[0]) > 0.005  # as decoded: the codebook's value
    # the same tokens: with the end as decoded, the end (the amount) is the decoded one either
    # way; by default the carried motion ends on the stated amount (test_amount_end.py)
    (kept,) = policy.propose("Open the scissors by 20 degrees.", obj, q_start=q0, seed=0,
                             sampling=policy_greedy(), keep_end=False)  # fmt: skip
    k = kept.as_dict()
    np.testing.assert_allclose(k["object_q"][0], q0, atol=1e-6)
    np.testing.assert_allclose(k["object_q"][-1], f["object_q"][-1], atol=1e-6)
    np.testing.assert_allclose(d["object_q"][-1, 0], q0[0] + np.radians(20.0), atol=1e-5)


def test_a_generated_grasp_is_brought_onto_the_part():
    """With the touch (the default) a proposal's grasp keyframe ends on the moved part's
    pushing side where it decoded off it; the tokens and fingers are the draw's own."""
    import torch

    from policies.lm.contact_closure import MAX_DEPTH_M, closing_shift
    from policies.lm.policy import TokenPolicy

    policy = TokenPolicy.load("policies/defaults/models/lm")
    obj = make_object("box", 13)
    j = 0
    moved_part = obj.part_index(obj.joints[j].part)
    text = "Open the box's lid by 40 degrees."
    hand = policy.tokenizer.model.hand
    moved = 0
    for seed in range(6):
        (on,) = policy.propose(text, obj, joint=j, seed=seed)
        (off,) = policy.propose(text, obj, joint=j, seed=seed, keep_touch=False)
        a, b = on.as_dict(), off.as_dict()
        assert torch.equal(on.tokens, off.tokens)
        np.testing.assert_array_equal(a["hand_pose"], b["hand_pose"])
        np.testing.assert_array_equal(a["object_q"], b["object_q"])
        q0 = a["object_q"][0].astype(np.float64)
        way = float(np.sign(a["object_q"][-1, j] - q0[j]))
        skin = []
        for d in (a, b):
            with torch.no_grad():
                args = (torch.as_tensor(d[k][:1]) for k in ("hand_rot", "hand_pose", "hand_trans"))
                out = hand(*args)
            skin.append(out.vertices[0].numpy().astype(np.float64))
        shift = b["hand_trans"][0].astype(np.float64) - a["hand_trans"][0]
        expected = closing_shift(skin[1], obj, j, q0, way)
        np.testing.assert_allclose(-shift, expected, atol=2e-6)
        if np.any(expected):
            moved += 1
            # The pushing-side skin point nearest the part now touches it.
            assert not closing_shift(skin[0], obj, j, q0, way, max_gap=1.0, max_depth=1.0).any()
            deepest = obj.part_signed_distances(skin[0], q0)[moved_part].min()
            assert -MAX_DEPTH_M - 5e-4 <= deepest <= 1e-3
    assert moved >= 1


def policy_greedy():
    from policies.lm.generate import SamplingConfig

    return SamplingConfig(temperature=0.0)


def test_anchoring_per_joint_keeps_or_shifts_a_still_joint():
    from haoi_envs.objects.start_anchor import anchored_to_start

    q = np.stack([np.linspace(0.2, 1.0, 5), np.full(5, 0.4)], axis=1)  # (T, J): one still joint
    start = np.array([0.1, 0.0])
    kept = anchored_to_start(q, start)  # the retargeter's: a still joint as recorded
    np.testing.assert_allclose(kept[:, 1], 0.4)
    shifted = anchored_to_start(q, start, shift_still=True)
    np.testing.assert_allclose(shifted[:, 1], 0.0)
    for out in (kept, shifted):
        np.testing.assert_allclose(out[[0, -1], 0], [0.1, 1.0])  # the start, the end kept
