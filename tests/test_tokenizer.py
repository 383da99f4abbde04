"""The tokenizer model: config, quantizer, decoding factorisation, losses, encode/decode."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch
from test_tokenizer_fixtures import build_fake_dataset, tiny_config

from haoi_envs.data import HaoiLangDataset
from haoi_envs.errors import HaoiError, InvalidChoiceError
from haoi_envs.geometry.rotations import (
    axis_angle_to_matrix,
    matrix_to_axis_angle,
    matrix_to_rot6d,
    rot6d_to_matrix,
)
from haoi_envs.objects import make_object
from policies.tokenizer import (
    VARIANTS,
    FrameTable,
    Tokenizer,
    TokenizerConfig,
    TokenizerInputError,
    TokenizerModel,
    VectorQuantizer,
    codebook_stats,
    frames_from_sequence,
)
from policies.tokenizer.frames import ObjectBank, grasp_anchor
from policies.tokenizer.losses import (
    joint_loss,
    mesh_loss,
    object_signed_distances,
    penetration_loss,
)
from policies.tokenizer.mlp import mlp
from policies.tokenizer.model import (
    TRANS_SCALE_M,
    _Context,
    _placed,
    apply_mlp,
    joint_motion,
)


@pytest.fixture(scope="session")
def data_root(tmp_path_factory):
    return build_fake_dataset(tmp_path_factory.mktemp("tok_data"))


@pytest.fixture(scope="session")
def table(data_root):
    return FrameTable(HaoiLangDataset(data_root, "train"), num_points=64)


def _model(seed=0, **kw) -> TokenizerModel:
    torch.manual_seed(seed)
    return TokenizerModel(tiny_config(**kw))


# ---------------------------------------------------------------- config
def test_config_defaults_follow_the_paper_and_round_trip_json():
    c = TokenizerConfig()
    assert (c.codebook_size, c.codebook_dim, c.num_points) == (1024, 512, 2048)
    assert c.token_names == ("g", "l", "r1", "j") and not c.shared_codebook
    weights = [c.weight_global, c.weight_local, c.weight_refine, c.weight_penetration,
               c.weight_joint, c.weight_commit]  # fmt: skip
    assert weights == [1.0] * 6
    c2 = TokenizerConfig(variant="glr3j", codebook_size=2048, codebook_dim=256, ema=True)
    assert TokenizerConfig.from_json(c2.to_json()) == c2
    assert json.loads(c2.to_json())["codebook_size"] == 2048


def test_config_errors_name_the_field_and_choices():
    with pytest.raises(InvalidChoiceError, match="glrj"):
        TokenizerConfig(variant="glrx")
    with pytest.raises(TokenizerInputError, match="codebook_size"):
        TokenizerConfig(codebook_size=0)
    with pytest.raises(TokenizerInputError, match="unknown keys"):
        TokenizerConfig.from_dict({"codebook_sise": 3})
    with pytest.raises(TokenizerInputError, match="JSON"):
        TokenizerConfig.from_json("{not json")


@pytest.mark.parametrize(
    ("variant", "names"),
    [("gl", ("g", "l")), ("glr", ("g", "l", "r1")), ("glrj", ("g", "l", "r1", "j")),
     ("glr2j", ("g", "l", "r1", "r2", "j")), ("glr3j", ("g", "l", "r1", "r2", "r3", "j"))],
)  # fmt: skip
def test_variants_have_their_tokens_and_loss_terms(table, variant, names):
    m = _model(variant=variant)
    assert tiny_config(variant=variant).token_names == names
    out, loss = m(table.batch(torch.arange(8)))
    assert out.indices.shape == (8, len(names)) and out.indices.dtype == torch.int64
    assert ("refine" in loss.terms) == (variant != "gl")
    assert ("joint" in loss.terms) == variant.endswith("j")
    assert (out.joint_vec is not None) == variant.endswith("j")
    assert set(m.codebooks) == set(names)
    assert torch.isfinite(loss.total)


def test_keypoint_input_feeds_the_encoders_the_hand_models_keypoints(table):
    torch.manual_seed(1)
    n = 6
    rot, pose, tr = torch.randn(n, 3), 0.3 * torch.randn(n, 15, 3), torch.randn(n, 3)
    rot6 = matrix_to_rot6d(axis_angle_to_matrix(rot))
    pose6 = matrix_to_rot6d(axis_angle_to_matrix(pose)).reshape(n, 90)
    plain, kp = _model(keypoint_input=False), _model(keypoint_input=True)
    feats = _placed(kp._local_keypoints(pose6), rot6, tr)  # (N, 63), units of TRANS_SCALE_M
    ref = kp.hand.keypoints(rot, pose.reshape(n, 45), tr * TRANS_SCALE_M) / TRANS_SCALE_M
    assert torch.allclose(feats, ref.reshape(n, 63), atol=1e-5)
    for name in ("enc_g", "enc_l", "enc_r"):  # 63 more inputs for each hand encoder
        width = getattr(plain, name)[0].in_features
        assert getattr(kp, name)[0].in_features == width + 63, name
    b = table.batch(torch.arange(12))
    out, loss = kp(b)
    assert torch.isfinite(loss.total) and out.keypoints.shape == (12, 21, 3)
    kp.eval()
    tokens = kp.encode(b)
    again = kp.decode(tokens, b.object_index, b.objects, b.shape, b.joint)
    assert torch.equal(kp(b)[0].indices, tokens)
    assert torch.allclose(again.keypoints, kp(b)[0].keypoints, atol=1e-5)


# ---------------------------------------------------------------- quantizer
def test_quantizer_picks_the_nearest_entry_with_straight_through_gradient():
    torch.manual_seed(0)
    vq = VectorQuantizer(16, 4, beta=0.25, dead_threshold=0.0).eval()
    z = torch.randn(10, 4, requires_grad=True)
    q = vq(z)
    brute = torch.cdist(z.detach(), vq.embedding.detach()).argmin(1)
    assert torch.equal(q.indices, brute)
    assert torch.allclose(q.quantized, vq.embedding[brute])
    q.quantized.sum().backward()
    assert torch.allclose(z.grad, torch.ones_like(z))  # straight-through
    e = vq.embedding[brute].detach()
    expected = (1 + 0.25) * ((z.detach() - e) ** 2).mean()
    assert torch.allclose(q.loss, expected)


def test_nearest_k_ranks_entries_by_distance():
    torch.manual_seed(0)
    vq = VectorQuantizer(16, 4).eval()
    z = torch.randn(10, 4)
    ranked = vq.nearest_k(z, 5)
    d = torch.cdist(z, vq.embedding.detach())
    assert ranked.shape == (10, 5)
    assert torch.equal(ranked[:, 0], vq.nearest(z))
    assert torch.allclose(d.gather(1, ranked), d.sort(1).values[:, :5], atol=1e-5)
    for bad in (0, 17, True):
        with pytest.raises(TokenizerInputError, match=r"\[1, 16\]"):
            vq.nearest_k(z, bad)
    with pytest.raises(TokenizerInputError, match=r"\(N, 4\)"):
        vq.nearest_k(z[:, :3], 2)


def test_commitment_trains_the_codebook_only_without_ema():
    torch.manual_seed(0)
    vq = VectorQuantizer(8, 4, dead_threshold=0.0).eval()
    z = torch.randn(6, 4, requires_grad=True)
    vq(z).loss.backward()
    assert vq.embedding.grad is not None and vq.embedding.grad.abs().sum() > 0
    ema = VectorQuantizer(8, 4, ema=True, dead_threshold=0.0).eval()
    assert not ema.embedding.requires_grad
    q = ema(z)
    e = ema.embedding[q.indices].detach()
    assert torch.allclose(q.loss, 0.25 * ((z.detach() - e) ** 2).mean())


def test_ema_moves_entries_toward_their_assigned_latents():
    torch.manual_seed(0)
    vq = VectorQuantizer(4, 2, ema=True, decay=0.5, dead_threshold=0.0).train()
    target = torch.tensor([[3.0, 3.0]]).repeat(8, 1)
    k = int(vq.nearest(target)[0])
    before = (vq.embedding[k] - target[0]).norm()
    for _ in range(10):
        vq(target)
    after = (vq.embedding[k] - target[0]).norm()
    assert after < 0.05 * before
    assert vq.usage[k] > 0.9 * 8


def test_dead_codes_are_reset_from_the_batch():
    torch.manual_seed(0)
    vq = VectorQuantizer(32, 4, decay=0.5, dead_threshold=0.5, dead_every=3).train()
    z = torch.randn(64, 4) * 0.1 + 5.0  # far from the random initial entries
    vq(z)  # first step: every entry is dead and is re-initialised from z
    d = torch.cdist(vq.embedding.detach(), z).amin(1)
    assert d.max() < 0.1
    # An entry that is never chosen again decays below the threshold and is reset.
    vq.embedding.data[0] = torch.tensor([100.0, 100.0, 100.0, 100.0])
    for _ in range(6):
        vq(z)
    assert torch.cdist(vq.embedding.detach()[:1], z).amin() < 0.1


def test_dead_codes_reset_onto_a_one_dimensional_latent_set_are_used():
    # Latents on a curve of unit spread per dimension, like the <j> branch's normalised ones:
    # reset entries must land on the curve, not beside it.
    torch.manual_seed(0)
    dim, k = 512, 1024
    w, phase = torch.randn(dim) * 0.3, torch.rand(dim) * 6.3

    def curve(n):
        return torch.sin(torch.rand(n, 1) * w + phase) * 2**0.5

    vq = VectorQuantizer(k, dim, decay=0.99, dead_threshold=0.01, dead_every=20).train()
    for _ in range(600):
        vq(curve(128))
    used = torch.unique(vq.eval()(curve(50000)).indices).numel()
    assert used > 0.8 * k, used


def test_training_coverage_counts_entries_assigned_since_the_last_round():
    torch.manual_seed(0)
    vq = VectorQuantizer(8, 2, dead_threshold=0.0)
    with torch.no_grad():
        vq.embedding.copy_(torch.arange(16.0).view(8, 2))
    vq.train()
    vq(torch.tensor([[0.1, 1.0], [2.1, 3.0]]))  # entries 0 and 1
    assert vq.training_coverage() == 2 / 8
    assert vq.training_coverage() == 0.0  # a new round
    vq.eval()
    vq(torch.tensor([[4.0, 5.0]]))  # evaluation does not count
    assert vq.training_coverage(reset=False) == 0.0


def test_shared_codebook_is_one_table_for_every_token(table):
    m = _model(shared_codebook=True, variant="glr2j")
    assert list(m.codebooks) == ["shared"]
    assert all(m.codebook(n) is m.codebooks["shared"] for n in m.config.token_names)
    out, loss = m(table.batch(torch.arange(8)))
    assert "commit_shared" in loss.terms and out.indices.max() < 32


# ---------------------------------------------------------------- decoding factorisation
def test_refinement_starts_at_identity_and_composes_residuals(table):
    # In the object frame (the articulated frame conjugates the residual by the joint motion).
    m = _model(articulated_frame=False).eval()
    b = table.batch(torch.arange(6))
    out, _ = m(b)
    # Zero-initialised refinement head: the final grasp equals the coarse/local one.
    assert torch.allclose(rot6d_to_matrix(out.rot6d), rot6d_to_matrix(out.coarse_rot6d), atol=1e-6)
    assert torch.allclose(out.pose6d, out.local_pose6d)
    assert torch.allclose(out.trans, out.coarse_trans)
    # A fixed residual: rotation composed dR . R, pose and translation added.
    last = m.dec_r[-1]
    d_rot6 = torch.tensor([1.0, 0.3, 0.0, -0.2, 1.0, 0.1])
    d_pose, d_trans = torch.full((90,), 0.05), torch.tensor([0.1, -0.2, 0.3])
    with torch.no_grad():
        last.bias.copy_(torch.cat([d_rot6 - m.eye6, d_pose, d_trans]))
    out2, _ = m(b)
    dR = rot6d_to_matrix(d_rot6)
    expected = dR @ rot6d_to_matrix(out.coarse_rot6d)
    assert torch.allclose(rot6d_to_matrix(out2.rot6d), expected, atol=1e-5)
    assert torch.allclose(out2.pose6d, out.local_pose6d + d_pose, atol=1e-6)
    assert torch.allclose(out2.trans, out.coarse_trans + d_trans * TRANS_SCALE_M, atol=1e-6)


def test_object_features_are_cached_outside_training_until_the_weights_change(table):
    m = _model().eval()
    b = table.batch(torch.arange(6))
    with torch.no_grad():
        first = m.encode(b)
        ((f1, _),) = m._object_piece(b.object_index, b.objects)
        assert m._features  # cached
        with torch.no_grad():
            for p in m.point_encoder.parameters():
                p.mul_(1.5)  # an in-place change, like an optimiser step
        ((f2, _),) = m._object_piece(b.object_index, b.objects)
    assert not torch.allclose(f1, f2)
    assert torch.allclose(f2, m.point_encoder(b.objects.clouds(torch.unique(b.object_index))))
    assert first.shape == (6, 4)


def test_pieces_apply_the_first_layer_like_a_concatenation():
    torch.manual_seed(0)
    net = mlp(5 + 4 + 3, 16, 2, 1)
    table, ids = torch.randn(7, 5), torch.tensor([0, 3, 3, 6])
    table2, ids2 = torch.randn(9, 5), torch.tensor([8, 1, 0, 2])
    objs, which = torch.randn(2, 4), torch.tensor([1, 0, 1, 1])
    dense = torch.randn(4, 3)
    want = net(torch.cat([table[ids] + table2[ids2], objs[which], dense], -1))
    got = apply_mlp(net, [[(table, ids), (table2, ids2)], [(objs, which)], [(dense, None)]])
    assert torch.allclose(got, want, atol=1e-6)
    with pytest.raises(TokenizerInputError, match="add up"):
        apply_mlp(net, [[(dense, None)]])


def test_joint_motion_is_the_moved_parts_motion_and_inverts():
    for category in ("laptop", "cabinet"):  # revolute, prismatic
        obj = make_object(category, 1)
        j = 0
        part = obj.part_index(obj.joints[j].part)
        hi = obj.joint_ranges[j, 1]
        q = torch.zeros(3, obj.num_joints, dtype=torch.float64)
        q[:, j] = torch.tensor([0.0, 0.4 * hi, 0.9 * hi])
        axis = torch.as_tensor(obj.joint_axis_world(j, None)).expand(3, 3)
        origin = torch.as_tensor(obj.joint_origin_world(j, None)).expand(3, 3)
        rev = torch.full((3,), obj.joints[j].type == "revolute")
        motion = joint_motion(axis * q[:, j : j + 1], axis, origin, rev)
        p0 = torch.as_tensor(obj.part_pose(part, None))
        for k in range(3):
            pk = torch.as_tensor(obj.part_pose(part, q[k].numpy()))
            assert torch.allclose(motion.rot[k] @ p0[:3, :3], pk[:3, :3], atol=1e-9)
            assert torch.allclose(motion.rot[k] @ p0[:3, 3] + motion.trans[k], pk[:3, 3], atol=1e-9)
        rot6 = torch.randn(3, 6, dtype=torch.float64)
        rot6 = matrix_to_rot6d(rot6d_to_matrix(rot6))
        trans = torch.randn(3, 3, dtype=torch.float64)
        back = motion.from_rest(*motion.to_rest(rot6, trans))
        assert torch.allclose(back[0], rot6, atol=1e-9) and torch.allclose(back[1], trans)


def test_a_hand_moving_with_the_part_keeps_its_global_and_local_tokens(table):
    m = _model().eval()
    b = table.batch(torch.arange(4))
    axis, origin, rev = b.objects.joint_frames(b.object_index, b.joint)
    # Move every hand with its part by a further 0.3 rad (or 3 cm) of joint travel.
    extra = torch.where(rev, 0.3, 0.03)[:, None] * axis
    motion = joint_motion(b.joint_vec + extra, axis, origin, rev)
    back = joint_motion(b.joint_vec, axis, origin, rev)
    rot6, trans = back.to_rest(matrix_to_rot6d(axis_angle_to_matrix(b.rot)), b.trans)
    rot6, trans = motion.from_rest(rot6, trans)
    moved = replace(b, rot=matrix_to_axis_angle(rot6d_to_matrix(rot6)), trans=trans,
                    joint_vec=b.joint_vec + extra)  # fmt: skip

    def z_g(model, batch):
        feat = model._object_piece(batch.object_index, batch.objects)
        ctx = _Context.of(batch.objects, batch.object_index, batch.joint,
                          model.config.anchor_translation)  # fmt: skip
        motion = ctx.motion(batch.joint_vec) if model.articulated else None
        return model._encode_hand(batch, feat, motion, ctx.anchor)["g"]

    assert torch.allclose(z_g(m, b), z_g(m, moved), atol=1e-4)
    # Without the articulated frame the global latent follows the hand.
    m2 = _model(articulated_frame=False).eval()
    assert (z_g(m2, b) - z_g(m2, moved)).abs().max() > 0.05


def test_grasp_anchor_is_the_moved_parts_grasp_region_centre():
    cab = make_object("cabinet", 0)
    bank = ObjectBank(16)
    k = bank.add(cab)
    joints = torch.arange(cab.num_joints)
    got = bank.anchors(torch.full_like(joints, k), joints)
    assert got.shape == (cab.num_joints, 3)
    for j, spec in enumerate(cab.joints):
        pose = cab.part_pose(spec.part)
        centers = [r.center for r in cab.grasp_regions if r.part == spec.part]
        assert centers, spec.part
        want = pose[:3, :3] @ np.mean(centers, axis=0) + pose[:3, 3]
        assert np.allclose(got[j].numpy(), want, atol=1e-6)
        assert np.allclose(grasp_anchor(cab, spec.part), want)
    # A part without grasp regions: its frame's origin.
    assert not any(r.part == "body" for r in cab.grasp_regions)
    assert np.allclose(grasp_anchor(cab, "body"), cab.part_pose("body")[:3, 3])


def test_translation_is_tokenised_from_the_anchor(table):
    m = _model().eval()
    b = table.batch(torch.arange(6))
    feat = m._object_piece(b.object_index, b.objects)
    ctx = _Context.of(b.objects, b.object_index, b.joint, True)
    assert (ctx.anchor.norm(dim=-1) > 0).all()
    shift = torch.tensor([0.05, -0.02, 0.03])
    moved = replace(b, trans=b.trans + shift)
    a = m._encode_hand(b, feat, None, ctx.anchor)
    c = m._encode_hand(moved, feat, None, ctx.anchor + shift)
    assert torch.allclose(a["hand"], c["hand"], atol=1e-5)
    assert torch.allclose(a["g"], c["g"], atol=1e-5)
    # Decoding adds the anchor back: the same tokens give hands the anchor offset apart.
    tokens = m.encode(b)
    out = m.decode(tokens, b.object_index, b.objects, None, b.joint)
    plain = TokenizerModel(replace(m.config, anchor_translation=False))
    plain.load_state_dict(m.state_dict())
    off = plain.eval().decode(tokens, b.object_index, b.objects, None, b.joint)
    rest = ctx.motion(out.joint_vec)
    assert torch.allclose(out.trans - off.trans, (rest.rot @ ctx.anchor[..., None])[..., 0],
                          atol=1e-5)  # fmt: skip


@pytest.mark.parametrize("axis_frame, width", [(True, 1), (False, 3)])
def test_joint_branch_works_on_the_axis_value(table, axis_frame, width):
    m = _model(joint_axis_frame=axis_frame).eval()
    assert m.enc_j[0].in_features == width and m.dec_j[-1].out_features == width
    b = table.batch(torch.arange(8))
    out = m.decode(m.encode(b), b.object_index, b.objects, None, b.joint)
    axis, _, _ = b.objects.joint_frames(b.object_index, b.joint)
    off_axis = torch.linalg.cross(out.joint_vec, axis).norm(dim=-1)
    if axis_frame:  # the decoded J lies on the joint axis, like every true J
        assert off_axis.max() < 1e-6
    else:
        assert off_axis.max() > 1e-4
    assert torch.linalg.cross(b.joint_vec, axis).norm(dim=-1).max() < 1e-5


def test_decoding_names_the_moved_joint_of_an_object_with_several():
    tok = Tokenizer.from_config(tiny_config())
    glasses = make_object("eyeglasses", 0)
    assert glasses.num_joints == 2
    tokens = torch.zeros(3, 4, dtype=torch.int64)
    with pytest.raises(TokenizerInputError, match="pass joint="):
        tok.decode(tokens, glasses)
    name = glasses.joints[1].name
    by_name = tok.decode(tokens, glasses, joint=name)
    by_index = tok.decode(tokens, glasses, joint=1)
    assert torch.equal(by_name.keypoints, by_index.keypoints)
    # The joint decides the rest frame: the other temple gives another hand.
    assert not torch.allclose(by_index.keypoints, tok.decode(tokens, glasses, joint=0).keypoints)
    with pytest.raises(TokenizerInputError, match=r"valid: \[0, 1\]"):
        tok.decode(tokens, glasses, joint=5)
    with pytest.raises(InvalidChoiceError, match="Did you mean"):
        tok.decode(tokens, glasses, joint=name + "x")


def test_refinement_encoder_can_see_the_coarse_hand(table):
    plain, seeing = _model(), _model(residual_encoder=True)
    w = plain.enc_r[0].in_features
    assert seeing.enc_r[0].in_features == w + 6 + 90 + 3
    seeing(table.batch(torch.arange(5, 10)))  # the first step initialises the codebooks
    b = table.batch(torch.arange(5))
    out, loss = seeing(b)
    loss.total.backward()
    hand = 6 + 90 + 3  # columns: target hand, coarse hand, object feature
    assert seeing.enc_r[0].weight.grad[:, hand : 2 * hand].abs().sum() > 0
    assert torch.equal(seeing.eval().encode(b), seeing.encode(b)) and out.indices.shape == (5, 4)


def test_forward_backward_reaches_every_branch(table):
    m = _model()
    _, loss = m(table.batch(torch.arange(16)))
    loss.total.backward()
    for name in ("point_encoder", "enc_g", "enc_l", "enc_r", "enc_j", "dec_g", "dec_l", "dec_r",
                 "dec_j"):  # fmt: skip
        grads = [p.grad for p in getattr(m, name).parameters()]
        assert all(g is not None for g in grads), name
        assert sum(float(g.abs().sum()) for g in grads) > 0, name


# ---------------------------------------------------------------- losses
def test_mesh_and_joint_losses_measure_squared_error_in_their_units():
    a = torch.zeros(2, 5, 3)
    b = a.clone()
    b[..., 0] = 0.02  # 2 cm everywhere
    assert mesh_loss(b, a, 0.01).item() == pytest.approx(4.0)
    assert mesh_loss(a, a, 0.01).item() == 0.0
    j = torch.tensor([[0.0, 0.5, 0.0]])
    assert joint_loss(j, j).item() == 0.0
    assert joint_loss(j, torch.zeros(1, 3)).item() == pytest.approx(0.25)


def test_penetration_loss_is_zero_far_away_and_positive_inside():
    obj = make_object("box", 0)
    from policies.tokenizer import ObjectBank

    bank = ObjectBank(16)
    k = bank.add(obj)
    q = torch.zeros(2, obj.num_joints)
    idx = torch.full((2,), k)
    centre = torch.as_tensor(obj.bounds().mean(0), dtype=torch.float32)
    far = centre + torch.tensor([5.0, 0.0, 0.0]) + 0.01 * torch.randn(2, 30, 3)
    sd_far = object_signed_distances(far, q, idx, bank)
    assert (sd_far > 0).all() and penetration_loss(sd_far, 0.01).item() == 0.0
    pc = obj.sample_point_cloud(30, seed=3)  # surface points, outward normals
    inner = torch.as_tensor(pc.points - 0.001 * pc.normals, dtype=torch.float32)
    inside = inner[None].repeat(2, 1, 1).requires_grad_(True)
    sd_in = object_signed_distances(inside, q, idx, bank)
    assert (sd_in < 0).all()
    loss = penetration_loss(sd_in, 0.01)
    assert loss.item() > 0
    assert loss.item() == pytest.approx(float((sd_in.detach() / 0.01).pow(2).mean()), rel=1e-5)
    loss.backward()
    assert inside.grad.abs().sum() > 0
    # The same as the object's own differentiable SDF.
    direct = obj.signed_distance_torch(inside.detach(), obj.part_poses_torch(q))
    assert torch.allclose(sd_in.detach(), direct.float(), atol=1e-6)


# ---------------------------------------------------------------- encode / decode
def test_encode_decode_round_trip(data_root):
    ds = HaoiLangDataset(data_root, "val")
    item, obj = ds[0], ds.object(0)
    tok = Tokenizer.from_config(tiny_config(), seed=1)
    tokens = tok.encode(item, obj)
    T = item["num_frames"]
    assert tokens.shape == (T, 4) and tokens.dtype == torch.int64
    assert int(tokens.min()) >= 0 and int(tokens.max()) < 32
    out = tok.decode(tokens, obj)
    assert out.rot.shape == (T, 3) and out.pose.shape == (T, 45) and out.trans.shape == (T, 3)
    assert out.keypoints.shape == (T, 21, 3) and out.vertices.shape == (T, 778, 3)
    assert out.joint_vec.shape == (T, 3) and out.vertices.dtype == torch.float32
    # Decoding is what the model's forward pass reconstructs, and re-encoding the decoded hand
    # is deterministic.
    # (The forward pass takes the nearest entries: the encoder's search off.)
    nearest = tok.encode(item, obj, search=1)
    fwd, _ = tok.model.eval()(frames_from_sequence(item, obj, tok.objects))
    assert torch.equal(fwd.indices, nearest)
    near_out = tok.decode(nearest, obj)
    assert torch.allclose(fwd.vertices, near_out.vertices, atol=1e-6)
    assert torch.equal(tok.encode(item, obj), tokens)
    # Keypoints come from the decoded parameters through the hand model.
    kp = tok.model.hand(out.rot, out.pose, out.trans).keypoints
    assert torch.allclose(kp, out.keypoints, atol=1e-4)


@pytest.mark.parametrize(
    ("variant", "residual"), [("glrj", False), ("gl", False), ("glr2j", False), ("glrj", True),
                              ("glr2j", True)],
)  # fmt: skip
def test_encoder_search_never_decodes_worse_than_the_nearest_entries(
    table, variant, residual, monkeypatch
):
    model = _model(variant=variant, residual_encoder=residual).eval()
    b = table.batch(torch.arange(min(len(table), 48)))
    shape = None if not bool(b.shape.any()) else b.shape
    gt = model.hand.keypoints(b.rot, b.pose, b.trans, shape)

    def error(tokens):  # (N,) m
        out = model.decode(tokens, b.object_index, b.objects, b.shape, b.joint)
        return (out.keypoints - gt).norm(dim=-1).mean(-1)

    near = model.encode(b)
    assert torch.equal(model.encode(b, search=1), near)
    searched = model.encode(b, search=6)
    # The nearest entry is among the candidates, so no frame gets worse, and some get better.
    assert bool((error(searched) <= error(near) + 1e-6).all())
    assert float(error(searched).mean()) < float(error(near).mean())
    names = model.config.token_names
    # With the residual encoder every refinement token follows <g>'s coarse hand.
    moved = {"g", *names[2 : 2 + model.config.num_refine]} if residual else {"g", *names[2:3]}
    moved &= set(names) - {"j"}
    for i, name in enumerate(names):
        if name not in moved:
            assert torch.equal(searched[:, i], near[:, i]), name
    import policies.tokenizer.search as search_module

    monkeypatch.setattr(search_module, "SEARCH_CHUNK", 7)  # 1 frame of 6 candidates a chunk
    assert torch.equal(model.encode(b, search=6), searched)
    for bad in (0, 33, 2.0):
        with pytest.raises(TokenizerInputError, match=r"search.*\[1, 32\]"):
            model.encode(b, search=bad)


def test_bad_inputs_are_clear_errors(data_root):
    ds = HaoiLangDataset(data_root, "val")
    item, obj = dict(ds[0]), ds.object(0)
    tok = Tokenizer.from_config(tiny_config())
    bad = dict(item, hand_pose=item["hand_pose"][:, :40])
    with pytest.raises(TokenizerInputError, match="hand_pose"):
        tok.encode(bad, obj)
    with pytest.raises(TokenizerInputError, match="hand_trans"):
        tok.encode(dict(item, hand_trans=item["hand_trans"][:-1]), obj)
    with pytest.raises(TokenizerInputError, match="missing"):
        tok.encode({"hand_rot": item["hand_rot"]}, obj)
    tokens = tok.encode(item, obj)
    with pytest.raises(TokenizerInputError, match=r"\(N, 4\)"):
        tok.decode(tokens[:, :3], obj)
    with pytest.raises(TokenizerInputError, match=r"\[0, 32\)"):
        tok.decode(tokens + 100, obj)
    with pytest.raises(TokenizerInputError, match="integers"):
        tok.decode(tokens.float(), obj)
    with pytest.raises(HaoiError):
        tok.model("not a batch")


def test_codebook_stats_coverage_and_perplexity():
    cuc, ppl = codebook_stats(torch.tensor([0, 1, 2, 3]), 8)
    assert cuc == 0.5 and ppl == pytest.approx(4.0)
    cuc, ppl = codebook_stats(torch.tensor([5, 5, 5]), 8)
    assert cuc == 0.125 and ppl == pytest.approx(1.0)
    assert set(VARIANTS) == {"gl", "glr", "glrj", "glr2j", "glr3j", "single"}
