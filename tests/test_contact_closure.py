"""The grasp brought onto the moved part (:mod:`policies.lm.contact_closure`)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from haoi_envs.objects.registry import make_object
from policies.lm.contact_closure import MAX_GAP_M, close_contact_gap, closing_shift


def _faces(obj, j, q):
    """A surface point the opening motion moves away from (a hand there pushes the part open),
    one it moves into, and the outward normals there (the test's own reading)."""
    k = obj.part_index(obj.joints[j].part)
    cloud = obj.sample_point_cloud(512, q=q, seed=0)
    surface = cloud.points[cloud.part_id == k].astype(np.float64)
    sdf = obj.part_signed_distances
    g = np.stack([sdf(surface + e, q)[k] - sdf(surface - e, q)[k] for e in np.eye(3) * 1e-4], 1)
    normal = g / np.linalg.norm(g, axis=1, keepdims=True)
    vel = np.cross(obj.joint_axis_world(j, q), surface - obj.joint_origin_world(j, q))
    cos = np.einsum("ij,ij->i", normal, vel) / np.linalg.norm(vel, axis=1)
    behind, ahead = int(np.argmin(cos)), int(np.argmax(cos))
    assert cos[behind] < -0.9 and cos[ahead] > 0.9
    return surface, normal, behind, ahead


def _blob(point, normal, gap):
    """(4, 3) skin points on a line out of the surface, the nearest ``gap`` m off it."""
    return point + np.outer(gap + np.array([0.0, 0.004, 0.008, 0.012]), normal)


@pytest.fixture(scope="module")
def lid():
    obj = make_object("laptop", 0)
    j = 0
    q = np.asarray(obj.joint_ranges)[:, 0] + 0.6 * np.ptp(obj.joint_ranges, axis=1)
    return obj, j, q, *_faces(obj, j, q)


def test_a_hand_off_the_pushing_side_is_moved_onto_it(lid):
    obj, j, q, surface, normal, behind, _ = lid
    k = obj.part_index(obj.joints[j].part)
    skin = _blob(surface[behind], normal[behind], 0.006)
    shift = closing_shift(skin, obj, j, q, 1.0)
    assert np.linalg.norm(shift) == pytest.approx(0.006, abs=5e-4)
    assert np.dot(shift, normal[behind]) < -0.9 * np.linalg.norm(shift)  # along the normal
    after = obj.part_signed_distances(skin + shift, q)[k]
    assert after.min() == pytest.approx(0.0, abs=5e-4)
    # Pressed in by a given depth instead of touching.
    pressed = closing_shift(skin, obj, j, q, 1.0, press=0.002)
    assert obj.part_signed_distances(skin + pressed, q)[k].min() == pytest.approx(-0.002, abs=5e-4)


def test_a_hand_is_left_alone_off_the_pushing_side_or_far_or_already_touching(lid):
    obj, j, q, surface, normal, behind, ahead = lid
    near = _blob(surface[behind], normal[behind], 0.006)
    # Where the motion goes the other way, the same points sit on the side the part moves into.
    assert not closing_shift(near, obj, j, q, -1.0).any()
    assert not closing_shift(near, obj, j, q, 0.0).any()  # no motion
    # The face the opening moves into pushes only when the joint closes.
    front = _blob(surface[ahead], normal[ahead], 0.006)
    assert not closing_shift(front, obj, j, q, 1.0).any()
    assert closing_shift(front, obj, j, q, -1.0).any()
    # A gap wider than a grasp's, and a hand already on (or in) the part.
    far = _blob(surface[behind], normal[behind], MAX_GAP_M + 0.005)
    assert not closing_shift(far, obj, j, q, 1.0).any()
    for depth in (0.0, 0.003):
        on = _blob(surface[behind], normal[behind], -depth)
        assert not closing_shift(on, obj, j, q, 1.0).any()


def test_a_move_that_would_push_skin_into_a_part_is_refused(lid):
    obj, j, q, surface, normal, behind, _ = lid
    moved = obj.part_index(obj.joints[j].part)
    skin = _blob(surface[behind], normal[behind], 0.006)
    toward = -normal[behind]  # the way the closing moves the hand
    # A skin point 1 mm inside another part, on a face the move goes into.
    base = next(k for k in range(len(obj.parts)) if k != moved)
    cloud = obj.sample_point_cloud(2048, q=q, seed=1)
    pts = cloud.points[cloud.part_id == base].astype(np.float64)
    sdf = obj.part_signed_distances
    g = np.stack([sdf(pts + e, q)[base] - sdf(pts - e, q)[base] for e in np.eye(3) * 1e-4], 1)
    n = g / np.linalg.norm(g, axis=1, keepdims=True)
    b = int(np.argmin(n @ toward))
    assert n[b] @ toward < -0.5
    inside = pts[b] - 0.001 * n[b]
    both = np.vstack([skin, inside])
    assert sdf(inside[None], q)[base, 0] == pytest.approx(-0.001, abs=3e-4)
    # The move would take that point over 2 mm deep: refused.
    assert not closing_shift(both, obj, j, q, 1.0).any()
    # With a deep enough allowance it is taken.
    assert closing_shift(both, obj, j, q, 1.0, max_depth=0.02).any()


def _blob_hand(offsets):
    """A stand-in hand: its skin is ``offsets`` (V, 3) moved by the wrist translation."""

    def hand(rot, pose, trans, shape=None):
        return SimpleNamespace(vertices=trans[:, None, :] + torch.as_tensor(offsets)[None])

    return hand


def test_a_carried_motion_is_moved_onto_the_part_and_stays_on_it(lid):
    obj, j, q_mid, surface, normal, behind, _ = lid
    k = obj.part_index(obj.joints[j].part)
    part = obj.joints[j].part
    T = 8
    q = np.repeat(q_mid[None], T, 0)
    q[:, j] = q_mid[j] + np.linspace(0.0, 0.3, T)  # opening
    wrist = surface[behind] + 0.03 * normal[behind]
    offsets = (_blob(surface[behind], normal[behind], 0.005) - wrist).astype(np.float32)
    from policies.lm.follow_part import follow_part

    rot = np.zeros((T, 3))
    trans = np.repeat(wrist[None], T, 0)
    rot, trans = follow_part(rot, trans, obj, j, q, 0)
    hand = _blob_hand(offsets)
    new_rot, new_trans = close_contact_gap(rot, np.zeros((T, 45)), trans, hand, obj, j, q, 0)
    assert new_trans.dtype == np.float32 and new_trans.shape == (T, 3)
    skin0 = new_trans[0] + offsets
    assert obj.part_signed_distances(skin0, q[0])[k].min() == pytest.approx(0.0, abs=5e-4)
    # Every later frame is the moved grasp carried with the part.
    for t in range(T):
        pose = obj.part_pose(part, q[t]) @ np.linalg.inv(obj.part_pose(part, q[0]))
        r = Rotation.from_rotvec(new_rot[t]) * Rotation.from_rotvec(new_rot[0]).inv()
        np.testing.assert_allclose(r.as_matrix(), pose[:3, :3], atol=1e-5)
        np.testing.assert_allclose(
            new_trans[t], pose[:3, :3] @ new_trans[0] + pose[:3, 3], atol=1e-5
        )
    # A hand already on the part comes back unchanged.
    on = (_blob(surface[behind], normal[behind], 0.0) - wrist).astype(np.float32)
    same_rot, same_trans = close_contact_gap(
        rot, np.zeros((T, 45)), trans, _blob_hand(on), obj, j, q, 0
    )
    np.testing.assert_allclose(same_trans, trans, atol=1e-7)
    np.testing.assert_allclose(same_rot, rot, atol=1e-7)


def test_frames_before_the_grasp_frame_are_kept_and_the_shape_reaches_the_hand(lid):
    obj, j, q_mid, surface, normal, behind, _ = lid
    k = obj.part_index(obj.joints[j].part)
    T, f = 8, 3
    q = np.repeat(q_mid[None], T, 0)
    q[f:, j] = q_mid[j] + np.linspace(0.0, 0.3, T - f)
    wrist = surface[behind] + 0.03 * normal[behind]
    offsets = (_blob(surface[behind], normal[behind], 0.005) - wrist).astype(np.float32)
    from policies.lm.follow_part import follow_part

    rot, trans = follow_part(np.zeros((T, 3)), np.repeat(wrist[None], T, 0), obj, j, q, f)
    seen = []

    def hand(rot_, pose_, trans_, shape=None):
        seen.append(None if shape is None else shape.numpy())
        return SimpleNamespace(vertices=trans_[:, None, :] + torch.as_tensor(offsets)[None])

    shape = np.linspace(-1, 1, 10)
    new_rot, new_trans = close_contact_gap(rot, np.zeros((T, 45)), trans, hand, obj, j, q, f, shape)
    np.testing.assert_allclose(seen[0], shape[None], atol=1e-6)  # (1, 10), the given shape
    np.testing.assert_allclose(new_trans[:f], trans[:f], atol=1e-7)  # before the grasp: kept
    np.testing.assert_allclose(new_rot[:f], rot[:f], atol=1e-7)
    assert np.linalg.norm(new_trans[f] - trans[f]) == pytest.approx(0.005, abs=5e-4)
    skin = new_trans[f] + offsets
    assert obj.part_signed_distances(skin, q[f])[k].min() == pytest.approx(0.0, abs=5e-4)
