"""The single-codebook tokenizer (the evaluation's T2M-GPT-like baseline) and the language model
on it: tokens, losses, the encoder's search, save/load, soft latents, training and proposing."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_lm_train import _cfg, lm_config
from test_tokenizer_fixtures import build_fake_dataset, tiny_config

from haoi_envs.data import HaoiLangDataset
from policies.lm.policy import TokenPolicy
from policies.lm.prompts import build_prompt
from policies.lm.trainer import train_lm
from policies.lm.vocab import EG_ID, SG_ID, Vocabulary
from policies.tokenizer import FrameTable, Tokenizer, TokenizerConfig, TokenizerInputError
from policies.tokenizer.model import TokenizerModel, build_model
from policies.tokenizer.single_codebook import SingleCodebookModel


@pytest.fixture(scope="module")
def data_root(tmp_path_factory):
    return build_fake_dataset(tmp_path_factory.mktemp("single_data"))


@pytest.fixture(scope="module")
def table(data_root):
    return FrameTable(HaoiLangDataset(data_root, "train"), num_points=64)


def _model(seed=0, **kw) -> TokenizerModel:
    torch.manual_seed(seed)
    return build_model(tiny_config(variant="single", **kw))


def test_the_single_variant_has_one_token_and_reconstructs_j():
    c = TokenizerConfig(variant="single")
    assert c.token_names == ("s",) and c.codebook_names == ("s",)
    assert c.single and c.has_joint and c.num_refine == 0
    assert not TokenizerConfig().single
    m = _model()
    assert isinstance(m, SingleCodebookModel) and not m.articulated
    assert set(m.codebooks) == {"s"}
    keys = {k.split(".")[0] for k in m.state_dict()}
    assert {"enc_s", "dec_s", "dec_j", "codebooks", "point_encoder"} <= keys
    assert not keys & {"enc_g", "enc_l", "enc_r", "dec_g", "dec_l", "dec_r", "enc_j"}
    with pytest.raises(TokenizerInputError, match="'single' variant"):
        SingleCodebookModel(tiny_config())


def test_forward_gives_one_token_per_frame_and_every_branch_learns(table):
    m = _model()
    out, loss = m(table.batch(torch.arange(8)))
    assert out.indices.shape == (8, 1) and out.indices.dtype == torch.int64
    assert set(loss.terms) == {"global", "local", "penetration", "joint", "commit", "commit_s"}
    assert out.joint_vec.shape == (8, 3) and out.keypoints.shape == (8, 21, 3)
    # The coarse hand is the final one.
    assert torch.equal(out.coarse_rot6d, out.rot6d) and torch.equal(out.local_pose6d, out.pose6d)
    loss.total.backward()
    for name in ("enc_s", "dec_s", "dec_j", "point_encoder"):
        grads = [p.grad for p in getattr(m, name).parameters() if p.requires_grad]
        assert grads and all(g is not None and torch.isfinite(g).all() for g in grads), name
        assert any(float(g.abs().sum()) > 0 for g in grads), name


def test_training_lowers_the_loss_on_a_fixed_batch(table):
    m = _model()
    b = table.batch(torch.arange(32))
    opt = torch.optim.Adam(m.parameters(), lr=3e-3)
    first = last = None
    for _ in range(40):
        _, loss = m(b)
        opt.zero_grad()
        loss.total.backward()
        opt.step()
        value = float((loss.terms["local"] + loss.terms["joint"]).detach())
        first = value if first is None else first
        last = value
    assert last < 0.3 * first


def test_decoding_and_the_search_match_the_forward_pass(table):
    m = _model(seed=3).eval()
    b = table.batch(torch.arange(min(len(table), 48)))
    shape = None if not bool(b.shape.any()) else b.shape
    gt = m.hand.keypoints(b.rot, b.pose, b.trans, shape)
    near = m.encode(b)
    fwd, _ = m(b)
    assert torch.equal(fwd.indices, near)
    out = m.decode(near, b.object_index, b.objects, b.shape, b.joint)
    assert torch.allclose(out.vertices, fwd.vertices, atol=1e-6)
    assert torch.allclose(out.joint_vec, fwd.joint_vec, atol=1e-6)

    def error(tokens):
        o = m.decode(tokens, b.object_index, b.objects, b.shape, b.joint)
        return (o.keypoints - gt).norm(dim=-1).mean(-1)

    searched = m.encode(b, search=6)
    assert bool((error(searched) <= error(near) + 1e-6).all())
    assert float(error(searched).mean()) < float(error(near).mean())
    with pytest.raises(TokenizerInputError, match=r"\(N, 1\)"):
        m.decode(torch.zeros(4, 4, dtype=torch.int64), b.object_index[:4], b.objects)


def test_soft_latents_decode_like_tokens_and_carry_gradients(table):
    m = _model(seed=4).eval()
    b = table.batch(torch.arange(6))
    tokens = m.encode(b)
    out = m.decode(tokens, b.object_index, b.objects, None, b.joint)
    z = m.codebook("s").embedding[tokens[:, 0]].detach().clone().requires_grad_(True)
    rot6, trans, jv = m.decode_latents({"s": z}, b.object_index, b.objects, b.joint)
    assert torch.allclose(rot6, out.rot6d, atol=1e-5)
    assert torch.allclose(trans, out.trans, atol=1e-6)
    assert torch.allclose(jv, out.joint_vec, atol=1e-6)
    (rot6.sum() + trans.sum() + jv.sum()).backward()
    assert z.grad is not None and float(z.grad.abs().sum()) > 0
    with pytest.raises(TokenizerInputError, match="missing"):
        m.decode_latents({"g": z}, b.object_index, b.objects, b.joint)


def test_save_load_round_trip(data_root, tmp_path):
    ds = HaoiLangDataset(data_root, "val")
    tok = Tokenizer.from_config(tiny_config(variant="single"), seed=2)
    tok.save(tmp_path)
    back = Tokenizer.load(tmp_path)
    assert back.config == tok.config and isinstance(back.model, SingleCodebookModel)
    tokens = back.encode(ds[1], ds.object(1))
    assert tokens.shape == (ds[1]["num_frames"], 1)
    assert torch.equal(tokens, tok.encode(ds[1], ds.object(1)))


def test_the_language_model_speaks_one_column(data_root, tmp_path):
    tok_dir = tmp_path / "tok"
    Tokenizer.from_config(tiny_config(variant="single"), seed=0).save(tok_dir)
    vocab = Vocabulary(("s",), 32)
    p = build_prompt("generation", torch.zeros(5, 1, dtype=torch.int64), vocab)
    assert p.ids.tolist() == [SG_ID, EG_ID] and p.output_frames is None  # no <j> to give
    run = tmp_path / "lm"
    res = train_lm(_cfg(data_root, str(tok_dir), run, steps=4, val_every=2), lm_config())
    assert res.step == 4 and all(np.isfinite(res.losses))
    assert {"generation_nll", "prediction_nll"} <= set(res.metrics)
    policy = TokenPolicy.load(run)
    ds = HaoiLangDataset(data_root, "test")
    item, obj = ds.raw(0), ds.object(0)
    seqs = policy.propose(item["instruction"], obj, n=2, seed=0)
    for s in seqs:
        assert s.tokens.ndim == 2 and s.tokens.shape[1] == 1
        T = s.arrays["hand_rot"].shape[0]
        assert s.arrays["keypoints"].shape == (T, 21, 3)
        assert s.arrays["object_q"].shape == (T, obj.num_joints)
    pred = policy.propose(item["instruction"], obj, "prediction", context=item, n=1, seed=0)[0]
    assert pred.tokens.shape[1] == 1 and pred.meta["lm_task"] == "prediction"
