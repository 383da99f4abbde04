"""The MANO-like hand: proportions, mesh, kinematics, hinges, shape, gradients and errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import trimesh

from haoi_envs.constants import (
    FINGER_KEYPOINTS,
    KEYPOINT_NAMES,
    MANO_JOINT_NAMES,
    MANO_PARENTS,
    NUM_HAND_VERTICES,
)
from haoi_envs.errors import InvalidArgumentError
from haoi_envs.geometry.rotations import axis_angle_to_matrix, matrix_to_rot6d
from haoi_envs.hand import (
    BONES,
    FACES,
    HINGE_LIMITS,
    HINGE_NAMES,
    PART_FACES,
    PART_OF_VERTEX,
    SHAPE_NAMES,
    HandOutput,
    ManoLikeHand,
    bone_lengths,
    forward_numpy,
    hand_contains,
    hinges_to_pose,
    part_winding_numbers,
    pose_to_hinges,
    rest_keypoints,
)
from haoi_envs.hand.anatomy import DIGIT_FRAMES, MANO_DIGITS
from haoi_envs.hand.mesh_template import (
    PALM_WEIGHTS,
    REST_VERTICES,
    SEGMENT_WEIGHTS,
)

DT = torch.float64


@pytest.fixture(scope="module")
def hand() -> ManoLikeHand:
    return ManoLikeHand(dtype=DT)


def _random_hinges(n: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    lim = torch.tensor(HINGE_LIMITS, dtype=DT)
    return lim[:, 0] + (lim[:, 1] - lim[:, 0]) * torch.rand(n, 21, generator=g, dtype=DT)


def _random_params(n: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed + 100)
    rot = torch.randn(n, 3, generator=g, dtype=DT)
    trans = 0.3 * torch.randn(n, 3, generator=g, dtype=DT)
    return rot, hinges_to_pose(_random_hinges(n, seed)), trans


def _zeros(*lead: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    return (
        torch.zeros(*lead, 3, dtype=DT),
        torch.zeros(*lead, 45, dtype=DT),
        torch.zeros(*lead, 3, dtype=DT),
    )


def _kp(name: str) -> int:
    return KEYPOINT_NAMES.index(name)


# ---------------------------------------------------------------------------------------------
# Proportions and keypoint order


def test_adult_proportions():
    kp = rest_keypoints()
    hand_length = np.linalg.norm(kp[_kp("middle_tip")] - kp[_kp("wrist")])
    palm = np.linalg.norm(kp[_kp("middle_mcp")] - kp[_kp("wrist")])
    assert 0.180 <= hand_length <= 0.190
    assert 0.090 <= palm <= 0.100
    # Knuckle arc: ring and little MCPs 7 and 15 mm proximal of the middle MCP (+-2 mm).
    assert abs((kp[_kp("middle_mcp"), 0] - kp[_kp("ring_mcp"), 0]) - 0.007) < 0.002
    assert abs((kp[_kp("middle_mcp"), 0] - kp[_kp("little_mcp"), 0]) - 0.015) < 0.002
    # Breadth across the index and little MCPs (joint centres) well inside the 72-96 mm range.
    assert 0.05 < kp[_kp("index_mcp"), 1] - kp[_kp("little_mcp"), 1] < 0.07


def test_rest_pose_is_flat_and_keypoints_are_ordered():
    kp = rest_keypoints()
    assert np.all(np.abs(kp[[i for i in range(21) if not 1 <= i <= 4], 2]) < 1e-12)
    for finger, idx in FINGER_KEYPOINTS.items():
        dist = np.linalg.norm(kp[list(idx)], axis=1)
        assert np.all(np.diff(dist) > 0), finger  # each joint farther from the wrist
        tip = kp[idx[-1]]
        direction = kp[idx[-1]] - kp[idx[0]]
        along = (kp[list(idx)] - kp[idx[0]]) @ direction
        assert np.argmax(along) == 3, finger  # the tip is farthest along its finger
        assert np.allclose(tip, kp[idx[-1]])
    # Thumb on the +y side, little finger on the -y side, middle finger on the x axis.
    assert np.all(kp[1:5, 1] > 0) and np.argmax(kp[:, 1]) == _kp("thumb_tip")
    assert np.all(kp[2:5, 1] > kp[6:9, 1])  # thumb MCP, IP, tip radial of the index's
    assert np.all(kp[17:21, 1] < kp[13:17, 1]) and np.argmin(kp[:, 1]) == _kp("little_tip")
    assert np.allclose(kp[9:13, 1:], 0.0)
    assert np.all(kp[2:5, 2] < 0)  # the thumb hangs slightly palmar
    assert KEYPOINT_NAMES[4] == "thumb_tip" and KEYPOINT_NAMES[20] == "little_tip"


def test_joints_follow_mano_order(hand):
    out = hand(*_zeros())
    kp = out.keypoints
    for j, name in enumerate(MANO_JOINT_NAMES):
        digit, level = (name[:-1], int(name[-1])) if j else ("wrist", 0)
        kp_name = "wrist" if j == 0 else f"{digit}_{('cmc', 'mcp', 'ip')[level - 1]}"
        if digit != "thumb" and j:
            kp_name = f"{digit}_{('mcp', 'pip', 'dip')[level - 1]}"
        assert torch.equal(out.joints[j], kp[_kp(kp_name)]), name


# ---------------------------------------------------------------------------------------------
# Mesh


def test_mesh_sizes_and_parts():
    assert REST_VERTICES.shape == (NUM_HAND_VERTICES, 3) == (778, 3)
    assert FACES.shape[1] == 3 and FACES.min() == 0 and FACES.max() == 777
    assert PART_OF_VERTEX.shape == (778,)
    assert len(PART_FACES) == 16
    assert sum(len(f) for f in PART_FACES) == len(FACES)
    for p, faces in enumerate(PART_FACES):
        assert np.all(PART_OF_VERTEX[faces] == p)  # a part's faces use only its vertices
    module = ManoLikeHand()
    assert module.faces.shape == FACES.shape and module.part_of_vertex.shape == (778,)
    assert all(
        np.array_equal(a.numpy(), b) for a, b in zip(module.part_faces, PART_FACES, strict=True)
    )


def _part_meshes(vertices: np.ndarray) -> list[trimesh.Trimesh]:
    meshes = []
    for faces in PART_FACES:
        used = np.unique(faces)
        meshes.append(trimesh.Trimesh(vertices[used], np.searchsorted(used, faces), process=False))
    return meshes


def test_every_part_is_closed_at_rest_and_posed(hand):
    rot, pose, trans = _random_params(3, seed=4)
    grasp = torch.zeros(21, dtype=DT)
    grasp[[HINGE_NAMES.index(n) for n in HINGE_NAMES if n.endswith("flex")]] = 1.2
    grasp = torch.minimum(grasp, torch.tensor(HINGE_LIMITS[:, 1], dtype=DT))
    pose = torch.cat([pose, hinges_to_pose(grasp)[None]])
    rot, trans = torch.cat([rot, torch.zeros(1, 3, dtype=DT)]), torch.cat([trans, trans[:1]])
    posed = hand(rot, pose, trans).vertices.numpy()
    for vertices in (REST_VERTICES, *posed):
        for p, mesh in enumerate(_part_meshes(vertices)):
            assert mesh.is_watertight, p
            assert mesh.is_winding_consistent, p
            assert mesh.volume > 0, p  # outward orientation


def test_skin_weights_blend_at_most_two_bones():
    assert np.allclose(PALM_WEIGHTS.sum(1), 1.0) and np.allclose(SEGMENT_WEIGHTS.sum(-1), 1.0)
    assert np.all((PALM_WEIGHTS > 0).sum(1) <= 2)
    assert np.all((SEGMENT_WEIGHTS > 0).sum(-1) <= 2)
    assert PALM_WEIGHTS.min() >= 0 and SEGMENT_WEIGHTS.min() >= 0
    # Rings at the joint centres blend half and half with the neighbouring bone.
    assert np.sum(np.isclose(SEGMENT_WEIGHTS, 0.5).sum(-1) == 2) == 15 * 8 + 10 * 8


def test_rest_mesh_and_rigid_motion(hand):
    out = hand(*_zeros())
    assert torch.allclose(out.vertices, torch.as_tensor(REST_VERTICES), atol=1e-15)
    rot = torch.tensor([0.4, -1.2, 2.0], dtype=DT)
    trans = torch.tensor([0.1, -0.2, 0.5], dtype=DT)
    moved = hand(rot, torch.zeros(45, dtype=DT), trans)
    r = axis_angle_to_matrix(rot)
    assert torch.allclose(moved.vertices, out.vertices @ r.T + trans, atol=1e-14)
    assert torch.allclose(moved.keypoints, out.keypoints @ r.T + trans, atol=1e-14)


def test_hand_contains_inside_and_outside(hand):
    out = hand(*_zeros())
    joints = out.joints
    assert hand_contains(joints, out).all()  # every joint centre is inside the hand
    far = joints + torch.tensor([0.0, 0.0, 0.05], dtype=DT)  # 5 cm above the back of the hand
    assert not hand_contains(far, out).any()
    palm_centre = torch.tensor([[0.045, -0.005, -0.004]], dtype=DT)
    assert hand_contains(palm_centre, out).all()
    # Agrees with trimesh's ray test on one closed part, for random points around it.
    rng = np.random.default_rng(0)
    part = 5  # middle2
    mesh = _part_meshes(out.vertices.numpy())[part]
    pts = mesh.bounds[0] + (mesh.bounds[1] - mesh.bounds[0]) * rng.random((300, 3))
    w = part_winding_numbers(torch.as_tensor(pts), out.vertices)[:, part]
    assert np.array_equal((w > 0.5).numpy(), mesh.contains(pts))


def test_hand_contains_batched(hand):
    rot, pose, trans = _random_params(2, seed=7)
    out = hand(rot, pose, trans)
    pts = torch.cat([out.joints, out.joints + 0.3], 1)  # (2, 32, 3)
    inside = hand_contains(pts, out)
    assert inside.shape == (2, 32)
    assert inside[:, :16].all() and not inside[:, 16:].any()
    assert hand_contains(torch.zeros(5, 3, dtype=DT), out).shape == (2, 5)


# ---------------------------------------------------------------------------------------------
# Kinematics


def test_wrist_equals_trans_exactly_and_global_transform(hand):
    rot, pose, trans = _random_params(8, seed=1)
    out = hand(rot, pose, trans)
    assert torch.equal(out.keypoints[:, 0], trans)
    assert torch.equal(out.joints[:, 0], trans)
    f32 = ManoLikeHand()
    kp32 = f32.keypoints(rot.float(), pose.float(), trans.float())
    assert torch.equal(kp32[:, 0], trans.float())
    t = out.transforms
    assert torch.allclose(t[..., :3, 3], out.joints)
    assert torch.equal(t[..., 3, :], torch.tensor([0, 0, 0, 1.0], dtype=DT).expand(8, 16, 4))
    r = t[..., :3, :3]
    assert torch.allclose(r @ r.transpose(-1, -2), torch.eye(3, dtype=DT).expand(8, 16, 3, 3))
    assert torch.allclose(r[:, 0], axis_angle_to_matrix(rot))


def test_chain_formula(hand):
    """G_k = G_parent @ [R(p_k) | J_k - J_parent] for every joint."""
    rot, pose, trans = _random_params(4, seed=2)
    out = hand(rot, pose, trans)
    rest = hand.rest_joints()
    local = axis_angle_to_matrix(pose.view(4, 15, 3))
    for k in range(1, 16):
        p = MANO_PARENTS[k]
        g = torch.eye(4, dtype=DT).repeat(4, 1, 1)
        g[:, :3, :3] = local[:, k - 1]
        g[:, :3, 3] = rest[k] - rest[p]
        assert torch.allclose(out.transforms[:, k], out.transforms[:, p] @ g, atol=1e-14)


def test_batching_over_leading_dims(hand):
    rot, pose, trans = _random_params(6, seed=3)
    shape = torch.randn(6, 10, dtype=DT)
    flat = hand(rot, pose, trans, shape)
    out = hand(rot.view(2, 3, 3), pose.view(2, 3, 45), trans.view(2, 3, 3), shape.view(2, 3, 10))
    assert out.vertices.shape == (2, 3, 778, 3)
    assert out.keypoints.shape == (2, 3, 21, 3)
    assert out.joints.shape == (2, 3, 16, 3)
    assert out.transforms.shape == (2, 3, 16, 4, 4)
    assert torch.allclose(out.vertices.view(6, 778, 3), flat.vertices, atol=1e-15)
    one = hand(rot[4], pose[4], trans[4], shape[4])
    assert one.vertices.shape == (778, 3)
    assert torch.allclose(one.vertices, out.vertices[1, 1], atol=1e-15)
    # A single (10,) shape applies to every hand and equals per-hand copies of it.
    shared = hand(rot.view(2, 3, 3), pose.view(2, 3, 45), trans.view(2, 3, 3), shape[0])
    copies = hand(rot, pose, trans, shape[:1].expand(6, 10))
    assert torch.allclose(shared.vertices.view(6, 778, 3), copies.vertices, atol=1e-14)
    kp = hand.keypoints(rot.view(3, 2, 3), pose.view(3, 2, 45), trans.view(3, 2, 3))
    assert kp.shape == (3, 2, 21, 3)
    assert torch.allclose(kp.view(6, 21, 3), hand(rot, pose, trans).keypoints)


def test_pose_45_and_90_forms_agree(hand):
    rot, pose, trans = _random_params(5, seed=5)
    d6 = matrix_to_rot6d(axis_angle_to_matrix(pose.view(5, 15, 3))).reshape(5, 90)
    a, b = hand(rot, pose, trans), hand(rot, d6, trans)
    assert torch.allclose(a.vertices, b.vertices, atol=1e-13)
    assert torch.allclose(a.keypoints, b.keypoints, atol=1e-13)
    rot6 = matrix_to_rot6d(axis_angle_to_matrix(rot))
    assert torch.allclose(hand(rot6, d6, trans).vertices, a.vertices, atol=1e-13)


def test_float32_matches_float64(hand):
    rot, pose, trans = _random_params(4, seed=6)
    ref = hand(rot, pose, trans)
    out = ManoLikeHand()(rot.float(), pose.float(), trans.float())
    assert out.vertices.dtype == torch.float32
    assert torch.allclose(out.vertices.double(), ref.vertices, atol=2e-6)


def test_gradients_match_finite_differences(hand):
    rot, pose, trans = _random_params(2, seed=8)
    pose = pose.clone()
    pose[0] = 0.0  # the rest pose: gradients through Rodrigues at exactly zero
    shape = 0.5 * torch.randn(2, 10, dtype=DT)
    inputs = tuple(x.clone().requires_grad_() for x in (rot, pose, trans, shape))
    some = torch.arange(0, 778, 23)  # 34 vertices covering every part

    def vertices(*a: torch.Tensor) -> torch.Tensor:
        return hand(*a).vertices[:, some]

    assert torch.autograd.gradcheck(lambda *a: hand.keypoints(*a), inputs)
    assert torch.autograd.gradcheck(vertices, inputs)
    shared = (inputs[0], inputs[1], inputs[2], shape[0].clone().requires_grad_())
    assert torch.autograd.gradcheck(vertices, shared)


def test_mesh_gradients_are_finite_in_float32():
    hand32 = ManoLikeHand()
    rot = torch.zeros(4, 3, requires_grad=True)
    pose = torch.zeros(4, 45, requires_grad=True)
    trans = torch.zeros(4, 3, requires_grad=True)
    shape = torch.zeros(10, requires_grad=True)
    hand32(rot, pose, trans, shape).vertices.square().sum().backward()
    for x in (rot, pose, trans, shape):
        assert torch.isfinite(x.grad).all() and x.grad.abs().sum() > 0


# ---------------------------------------------------------------------------------------------
# Hinges and limits


def test_hinge_names_and_limits():
    assert len(HINGE_NAMES) == 21 == len(set(HINGE_NAMES))
    assert HINGE_LIMITS.shape == (21, 2)
    assert np.all(HINGE_LIMITS[:, 0] < HINGE_LIMITS[:, 1])
    assert np.all(HINGE_LIMITS[:, 0] <= 0) and np.all(HINGE_LIMITS[:, 1] > 0)  # rest inside
    deg = dict(zip(HINGE_NAMES, np.degrees(HINGE_LIMITS), strict=True))
    for f in ("index", "middle", "ring", "little"):
        assert np.allclose(deg[f"{f}_mcp_flex"], [-30, 90])
        assert np.allclose(deg[f"{f}_pip_flex"], [0, 100])
        assert np.allclose(deg[f"{f}_dip_flex"], [0, 80])
        assert -20 <= deg[f"{f}_mcp_abd"][0] < 0 < deg[f"{f}_mcp_abd"][1] <= 30
    assert np.allclose(deg["thumb_mcp_flex"], [-10, 55])
    assert np.allclose(deg["thumb_ip_flex"], [-15, 80])
    assert sum(n.startswith("thumb") for n in HINGE_NAMES) == 5


def test_hinges_pose_round_trip_is_exact():
    angles = _random_hinges(500)
    pose = hinges_to_pose(angles)
    assert pose.shape == (500, 45)
    assert torch.allclose(pose_to_hinges(pose), angles, atol=1e-12)
    d6 = matrix_to_rot6d(axis_angle_to_matrix(pose.view(500, 15, 3))).reshape(500, 90)
    assert torch.allclose(pose_to_hinges(d6), angles, atol=1e-12)
    # Limits themselves, leading dims, numpy in and out.
    lim = torch.tensor(HINGE_LIMITS, dtype=DT).T.reshape(2, 1, 21)
    assert torch.allclose(pose_to_hinges(hinges_to_pose(lim)), lim, atol=1e-12)
    a_np = angles[:3].numpy()
    p_np = hinges_to_pose(a_np)
    assert isinstance(p_np, np.ndarray) and p_np.shape == (3, 45)
    assert np.allclose(pose_to_hinges(p_np), a_np, atol=1e-12)


def test_hinge_conversions_are_differentiable():
    angles = _random_hinges(2, seed=3).requires_grad_()
    assert torch.autograd.gradcheck(hinges_to_pose, (angles,))
    assert torch.autograd.gradcheck(lambda a: pose_to_hinges(hinges_to_pose(a)), (angles,))
    zero = torch.zeros(1, 21, dtype=DT, requires_grad=True)
    assert torch.autograd.gradcheck(hinges_to_pose, (zero,))


def test_hinges_are_products_of_axis_rotations():
    """A single hinge rotates about its digit's rest-frame axis."""
    for i, name in enumerate(HINGE_NAMES):
        digit = name.split("_")[0]
        axis_name = "xyz"[("rot", "flex", "abd").index(name.split("_")[-1])]
        frame = torch.as_tensor(DIGIT_FRAMES[MANO_DIGITS.index(digit)])
        a = torch.zeros(21, dtype=DT)
        a[i] = 0.5
        pose = hinges_to_pose(a).view(15, 3)
        moved = [k for k in range(15) if pose[k].abs().max() > 0]
        assert len(moved) == 1
        assert torch.allclose(pose[moved[0]], 0.5 * frame[:, "xyz".index(axis_name)], atol=1e-15)
    # MCP order: abduction then flexion, R = F Rz(abd) Ry(flex) F^T.
    a = torch.zeros(21, dtype=DT)
    a[HINGE_NAMES.index("index_mcp_abd")], a[HINGE_NAMES.index("index_mcp_flex")] = 0.2, 0.9
    f = torch.as_tensor(DIGIT_FRAMES[0])
    rz = axis_angle_to_matrix(torch.tensor([0, 0, 0.2], dtype=DT))
    ry = axis_angle_to_matrix(torch.tensor([0, 0.9, 0], dtype=DT))
    r = axis_angle_to_matrix(hinges_to_pose(a).view(15, 3)[0])
    assert torch.allclose(r, f @ rz @ ry @ f.T, atol=1e-14)


def test_hinge_directions_are_anatomical(hand):
    rest = hand.keypoints(*_zeros())

    def keypoints(**deg: float) -> torch.Tensor:
        a = torch.zeros(21, dtype=DT)
        for n, v in deg.items():
            a[HINGE_NAMES.index(n)] = math.radians(v)
        return hand.keypoints(torch.zeros(3, dtype=DT), hinges_to_pose(a), torch.zeros(3, dtype=DT))

    for f in ("index", "middle", "ring", "little"):
        tip = _kp(f"{f}_tip")
        flexed = keypoints(**{f"{f}_mcp_flex": 40, f"{f}_pip_flex": 40, f"{f}_dip_flex": 40})
        assert flexed[tip, 2] < rest[tip, 2] - 0.03  # curls toward the palm (-z)
        spread = keypoints(**{f"{f}_mcp_abd": 10})
        assert spread[tip, 1] > rest[tip, 1] + 0.01  # positive abduction goes toward the thumb
        # Flexion stays in the finger's plane: no sideways motion of the tip.
        d = torch.as_tensor(DIGIT_FRAMES[MANO_DIGITS.index(f)][:, 1])
        assert abs(((flexed[tip] - rest[tip]) @ d).item()) < 1e-12
    thumb = _kp("thumb_tip")
    curled = keypoints(thumb_mcp_flex=40, thumb_ip_flex=60)
    assert curled[thumb, 2] < rest[thumb, 2] - 0.01  # toward the palm ...
    assert curled[thumb, 1] < rest[thumb, 1] - 0.02  # ... and across it, toward the fingers
    abducted = keypoints(thumb_cmc_abd=40)
    assert abducted[thumb, 2] < rest[thumb, 2] - 0.03  # palmar abduction
    # A pinch is reachable within the limits (thumb tip to index tip under 1 cm).
    pinch = keypoints(thumb_cmc_abd=12, thumb_cmc_flex=11, thumb_cmc_rot=2, thumb_mcp_flex=35,
                      thumb_ip_flex=21, index_mcp_abd=3, index_mcp_flex=50, index_pip_flex=68,
                      index_dip_flex=56)  # fmt: skip
    assert torch.linalg.norm(pinch[thumb] - pinch[_kp("index_tip")]) < 0.01


# ---------------------------------------------------------------------------------------------
# Shape


def _scaled(i: int, beta: float = 1.0) -> np.ndarray:
    shape = np.zeros(10)
    shape[i] = beta
    return rest_keypoints(shape)


def test_shape_scales_bones_as_documented():
    assert len(SHAPE_NAMES) == 10
    base = bone_lengths(rest_keypoints())
    assert np.allclose(bone_lengths(_scaled(0)), 1.05 * base)  # global scale
    assert np.allclose(bone_lengths(_scaled(0, -2.0)), 0.90 * base)
    digits = ("thumb", "index", "middle", "ring", "little")
    digit_bones = {d: [4 * j + i for i in range(1, 4)] for j, d in enumerate(digits)}
    for d, i in (("thumb", 4), ("index", 5), ("middle", 6), ("ring", 7), ("little", 8)):
        lengths = bone_lengths(_scaled(i, 2.0))
        mask = np.zeros(20, dtype=bool)
        mask[digit_bones[d]] = True
        assert np.allclose(lengths[mask], 1.10 * base[mask]), d
        assert np.allclose(lengths[~mask], base[~mask]), d
    rest = rest_keypoints()
    long_palm = _scaled(1)
    assert np.isclose(long_palm[_kp("middle_mcp"), 0], 1.05 * rest[_kp("middle_mcp"), 0])
    assert np.allclose(long_palm[[1, 5, 9, 13, 17], 1], rest[[1, 5, 9, 13, 17], 1])
    broad = _scaled(2)
    assert np.allclose(broad[[1, 5, 9, 13, 17], 1], 1.05 * rest[[1, 5, 9, 13, 17], 1])
    assert np.allclose(broad[[1, 5, 9, 13, 17], 0], rest[[1, 5, 9, 13, 17], 0])
    for i in (3, 9):  # thickness and digit breadth leave the skeleton alone
        assert np.allclose(_scaled(i), rest)


def test_shape_scales_mesh_widths():
    zeros = (np.zeros(3), np.zeros(45), np.zeros(3))
    rest = forward_numpy(*zeros)["vertices"]
    thick = np.zeros(10)
    thick[3] = 2.0
    palm = PART_OF_VERTEX == 0
    v = forward_numpy(*zeros, shape=thick)["vertices"]
    assert np.allclose(v[palm, 2], 1.10 * rest[palm, 2])
    assert np.allclose(v[~palm], rest[~palm])
    wide = np.zeros(10)
    wide[9] = 2.0
    v = forward_numpy(*zeros, shape=wide)["vertices"]
    seg = PART_OF_VERTEX == 5  # middle2: axis along x at y = z = 0
    assert np.allclose(v[seg][:, 1:], 1.10 * rest[seg][:, 1:])
    assert np.allclose(v[palm], rest[palm])


# ---------------------------------------------------------------------------------------------
# Helpers, numpy API and errors


def test_bone_lengths_helper():
    assert len(BONES) == 20
    kp = rest_keypoints()
    lengths = bone_lengths(kp)
    assert lengths.shape == (20,)
    assert np.isclose(lengths[0], np.linalg.norm(kp[1]))  # wrist -> thumb CMC
    assert np.isclose(lengths[11], np.linalg.norm(kp[12] - kp[11]))  # middle DIP -> tip
    t = bone_lengths(torch.as_tensor(np.stack([kp, 2 * kp])).view(1, 2, 21, 3))
    assert t.shape == (1, 2, 20)
    assert torch.allclose(t[0, 1], 2 * torch.as_tensor(lengths))
    with pytest.raises(InvalidArgumentError, match=r"keypoints: expected shape \(\.\.\., 21, 3\)"):
        bone_lengths(np.zeros((20, 3)))


def test_forward_numpy_and_rest_keypoints(hand):
    rot, pose, trans = (x.numpy() for x in _random_params(2, seed=9))
    out = forward_numpy(rot, pose, trans)
    assert set(out) == {"vertices", "keypoints", "joints", "transforms"}
    assert out["vertices"].shape == (2, 778, 3) and out["vertices"].dtype == np.float64
    assert out["transforms"].shape == (2, 16, 4, 4)
    ref = hand(torch.as_tensor(rot), torch.as_tensor(pose), torch.as_tensor(trans))
    assert np.allclose(out["keypoints"], ref.keypoints.numpy())
    assert np.allclose(rest_keypoints(), hand.keypoints(*_zeros()).numpy())
    assert isinstance(ref, HandOutput)
    with pytest.raises(AttributeError):
        ref.vertices = None  # frozen


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((np.zeros(3), np.zeros(44), np.zeros(3), None), r"pose: expected .*got \(44,\)"),
        ((np.zeros(4), np.zeros(45), np.zeros(3), None), r"rot: expected shape \(3\).*got \(4,\)"),
        ((np.zeros((2, 3)), np.zeros((3, 45)), np.zeros((3, 3)), None), r"rot: .*\(3, 3\)"),
        ((np.zeros(3), np.zeros(45), np.zeros(2), None), r"trans: expected shape \(3\).*\(2,\)"),
        ((np.zeros(3), np.zeros(45), np.zeros(3), np.zeros(9)), r"shape: expected .*got \(9,\)"),
        ((np.zeros((2, 3)), np.zeros((2, 45)), np.zeros((2, 3)), np.zeros((3, 10))),
         r"shape: expected shape \(10,\) or \(2, 10\), got \(3, 10\)"),
    ],
)  # fmt: skip
def test_wrong_shapes_raise_naming_the_argument(hand, args, match):
    with pytest.raises(InvalidArgumentError, match=match):
        hand(*args)
    with pytest.raises(InvalidArgumentError, match=match):
        hand.keypoints(*args)


def test_hinge_conversions_reject_wrong_shapes():
    with pytest.raises(InvalidArgumentError, match=r"angles: expected shape \(\.\.\., 21\)"):
        hinges_to_pose(np.zeros(20))
    with pytest.raises(InvalidArgumentError, match=r"pose: expected shape \(\.\.\., 45\)"):
        pose_to_hinges(np.zeros(46))
