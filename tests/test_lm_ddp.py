"""Data-parallel training of the language model: 2 CPU processes over gloo give the weights (and
so the loss curve) of one process at the same global batch."""

from __future__ import annotations

import os
import socket
from dataclasses import replace

import pytest
import torch
import torch.multiprocessing as mp
from test_tokenizer_fixtures import build_fake_dataset, tiny_config

from policies.lm.checkpoint import load_lm_checkpoint
from policies.lm.config import LMConfig
from policies.lm.trainer import LMTrainConfig, train_lm
from policies.tokenizer import Tokenizer


def _config() -> LMConfig:
    # No dropout and no L_temp: the averaged gradient is then exactly the global batch's.
    return replace(
        LMConfig(),
        d_model=32,
        num_layers=1,
        num_heads=2,
        dropout=0.0,
        object_points=32,
        object_tokens=2,
        frame_stride=1,
        max_frames=8,
        min_frames=2,
        lambda_temp=0.0,
        corrupt_prob=0.1,
    )


def _args(data, tok, out) -> LMTrainConfig:
    return LMTrainConfig(
        data=data,
        tokenizer=tok,
        out=str(out),
        steps=3,
        batch_size=4,
        lr=3e-3,
        val_every=3,
        val_sequences=4,
        seed=2,
        device="cpu",
        search=1,
        progress=False,
    )


def _worker(rank: int, world: int, port: int, data: str, tok: str, out: str) -> None:
    os.environ.update(
        MASTER_ADDR="127.0.0.1",
        MASTER_PORT=str(port),
        WORLD_SIZE=str(world),
        RANK=str(rank),
        LOCAL_RANK=str(rank),
    )
    torch.set_num_threads(1)
    train_lm(_args(data, tok, out), _config())
    import torch.distributed as dist

    dist.destroy_process_group()


@pytest.mark.slow
def test_two_gloo_processes_match_one(tmp_path):
    data = build_fake_dataset(tmp_path / "data")
    tok = tmp_path / "tok"
    Tokenizer.from_config(tiny_config(), seed=0).save(tok)
    single = train_lm(_args(data, str(tok), tmp_path / "one"), _config())
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    mp.spawn(_worker, args=(2, port, data, str(tok), str(tmp_path / "two")), nprocs=2)
    a = load_lm_checkpoint(tmp_path / "one")
    b = load_lm_checkpoint(tmp_path / "two")
    assert a.step == b.step == 3
    for k in a.model_state:
        torch.testing.assert_close(a.model_state[k], b.model_state[k], rtol=1e-4, atol=1e-5)
    hist_a, hist_b = a.state["history"][-1]["metrics"], b.state["history"][-1]["metrics"]
    for k, v in hist_a.items():
        assert hist_b[k] == pytest.approx(v, rel=1e-4), k
    assert len(single.losses) == 3
