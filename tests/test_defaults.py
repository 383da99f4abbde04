"""The shipped default models: present, intact, within the size limit, reproducing their numbers."""

from __future__ import annotations

import json
import shlex
import shutil

import pytest

from policies.defaults import (
    default_imitation_policy,
    default_token_policy,
    imitation_categories,
    read_manifest,
    store,
    verify,
)


def test_shipped_models_are_listed_checksummed_and_small():
    m = read_manifest()
    assert m["format"] == store.FORMAT
    assert store.check_files() == []
    assert 0 < store.total_bytes() <= store.SIZE_LIMIT_BYTES
    assert set(imitation_categories()) <= set(m["test_instances"])
    assert (store.MODELS_DIR / store.CARD_FILE).read_text().startswith("# haoi default models")


def test_shipped_models_load_without_code_and_speak_the_same_vocabulary():
    tp = default_token_policy()
    assert tp.config.codebook_size == tp.tokenizer.config.codebook_size
    # every large matrix is stored in half precision, loaded into float32 parameters
    assert all(p.dtype.is_floating_point and p.dtype.itemsize == 4 for p in tp.model.parameters())
    for c in imitation_categories():
        pol = default_imitation_policy(c)
        assert pol is not None and not pol.training
    with pytest.raises(Exception, match=r"unknown category 'lap'.*Did you mean 'laptop'"):
        default_imitation_policy("lap")


def test_shipped_models_reproduce_their_recorded_held_out_numbers():
    """Tokenizer MPJPE, the LM's physics successes and two policies' successes on the shipped
    held-out sample, within the recorded tolerances."""
    r = verify(categories=["laptop", "box"])
    assert r.file_problems == []
    assert r.number_problems == [], r.measured
    rec = read_manifest()["sample"]["packed"]
    assert r.measured["tokenizer_mpjpe_mm"] == pytest.approx(rec["tokenizer_mpjpe_mm"], abs=0.5)
    assert r.ok


def test_a_damaged_model_file_is_named(tmp_path):
    root = tmp_path / "models"
    shutil.copytree(store.MODELS_DIR, root)
    w = root / "imitation" / "laptop" / "policy.safetensors"
    w.write_bytes(w.read_bytes()[:-8] + b"\0" * 8)
    (root / "stray.txt").write_text("x")
    problems = store.check_files(root)
    assert any(p.startswith("imitation/laptop/policy.safetensors: SHA-256") for p in problems)
    assert "stray.txt: not in the manifest" in problems
    assert not verify(root, numbers=False).ok
    with pytest.raises(store.ShippedModelError, match="no shipped models"):
        read_manifest(tmp_path)


def test_numbers_are_re_recorded_after_a_change_of_the_measuring_code(tmp_path, monkeypatch):
    from policies.defaults import sample as smp
    from policies.defaults.verify import record_numbers

    root = tmp_path / "models"
    shutil.copytree(store.MODELS_DIR, root)
    before = read_manifest(root)
    fake = {
        "tokenizer_mpjpe_mm": 1.5,
        "lm_physics": {"successes": 13, "n": 14, "per_category": {"laptop": 2}},
        "policy_success": {"laptop": {"successes": 3, "n": 10}},
    }
    seen = {}

    def measure(token_policy, policies, records, specs):
        seen["categories"] = sorted(policies)
        return json.loads(json.dumps(fake))

    monkeypatch.setattr(smp, "measure", measure)
    m = record_numbers(root, reason="a new decoding rule", categories=["laptop"])
    assert seen["categories"] == ["laptop"]
    packed = read_manifest(root)["sample"]["packed"]
    assert packed == m["sample"]["packed"]
    assert packed["lm_physics"]["successes"] == 13 and packed["tokenizer_mpjpe_mm"] == 1.5
    assert packed["policy_success"]["laptop"] == {"successes": 3, "n": 10}
    # Categories not re-measured keep their numbers; the original runs' stay as packed.
    assert packed["policy_success"]["box"] == before["sample"]["packed"]["policy_success"]["box"]
    assert m["sample"]["original"] == before["sample"]["original"]
    assert m["sample"]["recorded"]["reason"] == "a new decoding rule"
    card = (root / store.CARD_FILE).read_text()
    assert "re-measured at commit" in card and "a new decoding rule" in card
    assert "| LM greedy generation, physics successes | 6/14 | 13/14 |" in card
    assert store.check_files(root) == []  # the rewritten card is checksummed again
    w = root / "lm" / "latest.json"
    w.write_text(w.read_text() + " ")
    with pytest.raises(store.ShippedModelError, match=r"latest\.json"):
        record_numbers(root)
    assert read_manifest(root)["sample"]["packed"] == packed  # nothing rewritten


def test_every_recipe_command_is_a_valid_haoi_command():
    from haoi_envs.cli.main import build_parser

    recipe = json.loads((store.MODELS_DIR / store.RECIPE_FILE).read_text())
    parser = build_parser()
    assert len(recipe["steps"]) >= 8
    for step in recipe["steps"]:
        argv = step["command"]
        assert argv[0] == "haoi", shlex.join(argv)
        for name, values in step.get("for_each", {"_": ["_"]}).items():
            args = parser.parse_args([a.replace(name, values[0]) for a in argv[1:]])
            assert callable(args.func), shlex.join(argv)


def test_a_retrained_language_model_is_packed_beside_the_kept_policies(tmp_path):
    """``haoi models pack --keep-policies``: the new LM is packed and measured, the policies,
    their episodes and numbers are kept byte for byte, the old LM's evaluation is not."""
    from test_lm_train import _cfg, lm_config
    from test_tokenizer_fixtures import build_fake_dataset, tiny_config

    from haoi_envs.cli.main import build_parser
    from haoi_envs.errors import InvalidArgumentError
    from policies.checkpoints import sha256_of
    from policies.defaults.pack import PackConfig, pack
    from policies.lm.trainer import train_lm
    from policies.tokenizer import Tokenizer

    data = build_fake_dataset(tmp_path / "data")
    tok = tmp_path / "tok"
    Tokenizer.from_config(tiny_config(), seed=0).save(tok)
    lm = tmp_path / "lm"
    train_lm(_cfg(data, str(tok), lm, steps=2, val_every=2), lm_config())
    old = tmp_path / "old"
    shutil.copytree(store.MODELS_DIR, old)
    before = read_manifest(old)
    out = tmp_path / "models"
    recipe = str(old / store.RECIPE_FILE)
    m = pack(
        PackConfig(
            str(lm),
            {},
            data,
            None,
            str(out),
            recipe,
            sequences_per_category=1,
            keep_policies=str(old),
        ),
        progress=False,
    )
    assert store.check_files(out) == [] and m == read_manifest(out)
    kept = {k: v for k, v in before["files"].items() if k.startswith(store.IMITATION_DIR + "/")}
    assert len(kept) == 2 * len(before["imitation"])
    assert {k: m["files"][k] for k in kept} == kept
    assert m["sample"]["episodes"] == before["sample"]["episodes"]
    assert (out / "sample" / "episodes.jsonl").read_bytes() == (
        old / "sample" / "episodes.jsonl"
    ).read_bytes()
    for k in ("original", "packed"):
        assert m["sample"][k]["policy_success"] == before["sample"][k]["policy_success"]
    assert m["held_out"]["imitation"] == before["held_out"]["imitation"]
    assert m["held_out"]["lm"] == {}  # the old model's evaluation does not describe this one
    assert m["sample"]["sequences"] == 2 and m["sample"]["packed"]["lm_physics"]["n"] == 2
    assert set(m["sample"]["packed"]["lm_physics"]["per_category"]) <= {"laptop", "box"}
    assert m["sources"]["policies_kept_from"]["packed_at_commit"] == before["packed_at_commit"]
    assert m["fp16"]["laptop"] == before["fp16"]["laptop"]
    card = (out / store.CARD_FILE).read_text()
    assert "haoi eval generation` on" in (old / store.CARD_FILE).read_text()
    assert "haoi eval generation` on" not in card
    assert sha256_of(out / "lm" / "tokenizer" / "model.safetensors") != sha256_of(
        old / "lm" / "tokenizer" / "model.safetensors"
    )
    r = verify(out, categories=[])  # the new LM's numbers reproduce from the packed files
    assert r.ok, (r.file_problems, r.number_problems)
    # bad input: the policies given twice or not at all; a damaged kept folder
    parser = build_parser()
    base = ["models", "pack", "--lm", str(lm), "--data", data, "--recipe", recipe]
    for extra, match in (
        (["--keep-policies", str(old), "--imitation", f"laptop={old}"], "not both"),
        ([], "not neither"),
        (["--imitation", f"laptop={old}"], "needs --demos"),
    ):
        args = parser.parse_args([*base, *extra, "--out", str(tmp_path / "x")])
        with pytest.raises(InvalidArgumentError, match=match):
            args.func(args)
    assert not (tmp_path / "x").exists()
    with pytest.raises(InvalidArgumentError, match="demos"):
        pack(PackConfig(str(lm), {"laptop": str(old)}, data, None, str(tmp_path / "x"), recipe))
    (old / store.IMITATION_DIR / "box" / "policy.json").write_text("{}")
    with pytest.raises(store.ShippedModelError, match=r"box/policy\.json"):
        pack(
            PackConfig(str(lm), {}, data, None, str(tmp_path / "y"), recipe, keep_policies=str(old))
        )
    assert not (tmp_path / "y").exists()
