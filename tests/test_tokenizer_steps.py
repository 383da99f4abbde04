"""The tokenizer's steps outside the model class: residual quantisation and the encoder's search."""

from __future__ import annotations

import pytest
import torch
from test_tokenizer_fixtures import build_fake_dataset, tiny_config

import policies.tokenizer.search as search_module
from haoi_envs.data import HaoiLangDataset
from policies.tokenizer import FrameTable, TokenizerModel, VectorQuantizer
from policies.tokenizer.encoding import token_pass
from policies.tokenizer.pieces import apply_mlp
from policies.tokenizer.quantizer import quantize_residual
from policies.tokenizer.search import search_indices


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    root = build_fake_dataset(tmp_path_factory.mktemp("steps_data"))
    return FrameTable(HaoiLangDataset(root, "train"), num_points=64)


def test_residual_stages_quantise_what_the_previous_ones_left():
    torch.manual_seed(0)
    a, b = (VectorQuantizer(8, 4, dead_threshold=0.0).eval() for _ in range(2))
    z = torch.randn(5, 4)
    losses: dict[str, torch.Tensor] = {}
    out = quantize_residual([("shared", a), ("shared", b)], z, losses)
    qa = a(z)
    qb = b(z - qa.quantized)
    assert torch.equal(out.indices[0], qa.indices) and torch.equal(out.indices[1], qb.indices)
    assert torch.allclose(out.quantized, qa.quantized + qb.quantized)
    assert set(losses) == {"shared"}  # stages of one key add up
    assert torch.allclose(losses["shared"], qa.loss + qb.loss)


@pytest.mark.parametrize("residual", [False, True])
def test_a_search_of_one_candidate_keeps_the_nearest_entries(table, residual):
    torch.manual_seed(0)
    config = tiny_config(variant="glr2j", residual_encoder=residual, articulated_frame=False)
    model = TokenizerModel(config).eval()
    b = table.batch(torch.arange(12))
    with torch.no_grad():
        t = token_pass(model, b)
        assert torch.equal(t.indices, model.encode(b))
        enc = model._encode_hand(b, t.feat, None, t.ctx.anchor)  # the object frame
        assert t.coarse is not None
        r_in = model._refine_input(enc["hand"], enc["kp"], t.coarse)
        z_r = apply_mlp(model.enc_r, [[(r_in, None)], t.feat])
        near = dict(zip(config.token_names, t.indices.unbind(-1), strict=True))
        kept = dict(near)
        searched = search_indices(model, b, near, enc, z_r, 1, t.feat, t.ctx)
    assert near.keys() == kept.keys() and all(torch.equal(near[n], kept[n]) for n in near)
    for name in config.token_names:  # the only candidate is the nearest entry
        assert torch.equal(searched[name], near[name]), name


def test_the_search_decodes_the_same_in_chunks(table, monkeypatch):
    torch.manual_seed(1)
    model = TokenizerModel(tiny_config(variant="glrj", residual_encoder=True)).eval()
    b = table.batch(torch.arange(12))
    whole = model.encode(b, search=6)
    monkeypatch.setattr(search_module, "SEARCH_CHUNK", 7)  # 1 frame of 6 candidates a chunk
    assert torch.equal(model.encode(b, search=6), whole)
