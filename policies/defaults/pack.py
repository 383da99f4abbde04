"""Packing trained runs into the shipped default models (``haoi models pack``).

Large weight matrices are stored in fp16 (small tensors, statistics and integers stay as they
are) where that does not move the held-out sample's numbers beyond their tolerance
(:data:`policies.defaults.sample.TOLERANCES`); a model whose numbers move keeps fp32. Both sets
of numbers, the original runs' and the packed models', go in the manifest.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from haoi_envs.cli.outputs import apply_umask
from policies.defaults import sample as smp
from policies.defaults import store

HALF_MIN_NUMEL = 4096
"""Floating tensors with at least this many entries are stored in fp16."""


@dataclass(frozen=True)
class PackConfig:
    """What ``haoi models pack`` packs.

    Attributes:
        lm: a ``haoi train lm`` run (its tokenizer copy is packed with it).
        imitation: category -> ``haoi imitate`` run.
        data: the HAOI-Lang build the models were trained on (its test split gives the sample).
        demos: the demos root the policies were trained on (its test episodes give theirs).
        out: the models folder to write (replaced as a whole, atomically).
        recipe: the recipe file (copied in).
        eval_report: a ``haoi eval generation`` report of the language model (its
            ``results.json`` rows go into the model card), or ``None``.
        eval_row: the report's row of this model (default: the first that is not a baseline).
        sequences_per_category: sample sequences per category.
        episodes_per_category: sample imitation episodes per category.
        policy_eval_episodes: held-out episodes per category of the card's policy evaluation.
        half: try fp16 storage.
        keep_policies: a packed models folder whose imitation policies are kept as they are
            (their files, sample episodes, numbers and held-out evaluation), so that a retrained
            language model replaces only the shipped one; ``imitation`` and ``demos`` are then
            unused.
    """

    lm: str
    imitation: dict[str, str]
    data: str
    demos: str | None
    out: str
    recipe: str
    eval_report: str | None = None
    eval_row: str | None = None
    sequences_per_category: int = 2
    episodes_per_category: int = 10
    policy_eval_episodes: int = 100
    half: bool = True
    keep_policies: str | None = None
    extra: dict = field(default_factory=dict)


def half_state(state: dict[str, torch.Tensor], min_numel: int = HALF_MIN_NUMEL) -> dict:
    """A copy with the large floating tensors in fp16."""
    return {
        k: v.half() if v.is_floating_point() and v.numel() >= min_numel else v.clone()
        for k, v in state.items()
    }


def write_card_and_manifest(folder: Path, manifest: dict) -> None:
    """Writes a models folder's card (from ``manifest``) and then its manifest, each atomically;
    the card's checksum and size join the manifest's ``files`` and its ``bytes`` total."""
    from policies.checkpoints import sha256_of, write_text_atomic
    from policies.defaults.card import model_card

    card = folder / store.CARD_FILE
    write_text_atomic(card, model_card(manifest))
    files = manifest["files"]
    files[store.CARD_FILE] = {"sha256": sha256_of(card), "bytes": card.stat().st_size}
    manifest["bytes"] = sum(f["bytes"] for f in files.values())
    write_text_atomic(folder / store.MANIFEST_FILE, json.dumps(manifest, indent=1, sort_keys=True))


def commit_id() -> str:
    """The checkout's ``git describe --always --dirty`` (``"unknown"`` outside a checkout)."""
    try:
        root = Path(__file__).resolve().parents[2]
        out = subprocess.run(
            ["git", "-C", str(root), "describe", "--always", "--dirty"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        )
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _write_lm(src_run: str, dst: Path, half: bool) -> None:
    """Writes the LM run (latest checkpoint, no optimizer) and its tokenizer into ``dst``."""
    from policies.checkpoints import MODEL_FILE, sha256_of
    from policies.lm.checkpoint import TOKENIZER_DIR, load_lm_checkpoint, save_lm_checkpoint
    from policies.tokenizer.checkpoint import load_checkpoint, save_checkpoint

    ck = load_lm_checkpoint(src_run)
    tok = load_checkpoint(os.path.join(ck.run, TOKENIZER_DIR))
    tmp_tok = dst.parent / f".tok-{os.getpid()}"
    shutil.rmtree(tmp_tok, ignore_errors=True)
    tok_state = half_state(tok.model_state) if half else tok.model_state
    tok_ck = save_checkpoint(tmp_tok, tok.config, tok_state, tok.step, keep=1)
    os.makedirs(dst, exist_ok=True)
    os.replace(tok_ck, dst / TOKENIZER_DIR)
    shutil.rmtree(tmp_tok, ignore_errors=True)
    sha = sha256_of(dst / TOKENIZER_DIR / MODEL_FILE)
    config = replace(ck.config, tokenizer_sha256=sha)
    state = half_state(ck.model_state) if half else ck.model_state
    save_lm_checkpoint(
        str(dst), config, state, ck.step, state={"stage": ck.state.get("stage", "full")}
    )


def _write_policy(src_run: str, dst: Path, half: bool) -> None:
    from safetensors.torch import load_file, save_file

    from policies.imitation.checkpoint import POLICY_CONFIG_FILE, WEIGHTS_FILE

    dst.mkdir(parents=True, exist_ok=True)
    state = load_file(os.path.join(src_run, WEIGHTS_FILE))
    save_file(half_state(state) if half else state, str(dst / WEIGHTS_FILE))
    shutil.copyfile(os.path.join(src_run, POLICY_CONFIG_FILE), dst / POLICY_CONFIG_FILE)


def _sample(cfg: PackConfig, categories: list[str]):
    """(records, specs by category) of the sample: evenly spaced test-split items."""
    from haoi_envs.data import HaoiLangDataset
    from policies.imitation.evaluate import episode_specs

    records = []
    for c in categories:
        ds = HaoiLangDataset(cfg.data, "test", categories=[c])
        n = len(ds)
        idx = sorted({round(float(x)) for x in np.linspace(0, n - 1, cfg.sequences_per_category)})
        records += [ds.record(i) for i in idx]
    if cfg.keep_policies is not None:
        kept = smp.load_episodes(store.sample_path(store.SAMPLE_EPISODES, cfg.keep_policies))
        return records, smp.episodes_by_category(kept)
    specs = {
        c: episode_specs(str(cfg.demos), "test", c, cfg.episodes_per_category)
        for c in cfg.imitation
    }
    return records, specs


def _load(models: Path, categories):
    from policies.imitation.checkpoint import load_policy
    from policies.lm.policy import TokenPolicy

    tp = TokenPolicy.load(models / store.LM_DIR)
    pols = {c: load_policy(models / store.IMITATION_DIR / c)[0] for c in categories}
    return tp, pols


def _eval_rows(report: str | None, row: str | None) -> dict:
    """The model's rows of a ``haoi eval generation`` report, per task, means and intervals."""
    if not report:
        return {}
    res = json.loads((Path(report) / "results.json").read_text())
    out = {"report": os.path.abspath(report), "test_sequences": res.get("test_sequences")}
    baselines = {"Real", "Retrieval", "Regressor", "Hold last frame", "Linear fill"}
    for task, rows in res["tasks"].items():
        name = row or next((r for r in rows if r not in baselines), None)
        if name is None or name not in rows:
            continue
        keep = {}
        for metric, v in rows[name].items():
            if isinstance(v, dict) and "mean" in v:
                keep[metric] = {"mean": v["mean"], "interval": v.get("interval")}
        out[task] = {"row": name, "metrics": keep}
        for b in sorted(baselines & set(rows)):
            out[task].setdefault("baselines", {})[b] = {
                m: v["mean"] for m, v in rows[b].items() if isinstance(v, dict) and "mean" in v
            }
    return out


def _kept(cfg: PackConfig) -> dict | None:
    """The manifest of ``cfg.keep_policies`` once its files check out (``None`` without one).

    Raises:
        ShippedModelError: no manifest there, or files that fail their checksums.
        InvalidArgumentError: ``imitation`` runs given as well, or neither ``keep_policies``
            nor ``demos``.
    """
    from haoi_envs.errors import InvalidArgumentError

    if cfg.keep_policies is None:
        if cfg.demos is None:
            raise InvalidArgumentError(
                "packing imitation runs needs --demos (PackConfig.demos), the demos root they "
                "were trained on"
            )
        return None
    if cfg.imitation:
        raise InvalidArgumentError(
            "keep_policies keeps the policies of a packed models folder; give it or imitation "
            f"runs, not both (imitation: {sorted(cfg.imitation)})"
        )
    manifest = store.read_manifest(cfg.keep_policies)
    problems = store.check_files(cfg.keep_policies)
    if problems:
        raise store.ShippedModelError(
            f"the models folder {cfg.keep_policies!r} does not match its manifest, so its "
            "policies are not kept: " + "; ".join(problems)
        )
    return manifest


def pack(cfg: PackConfig, progress: bool = True) -> dict:
    """Packs the runs into ``cfg.out``; returns the manifest.

    With ``cfg.keep_policies`` the imitation policies are copied byte for byte from that
    models folder with their sample episodes, their numbers and their held-out evaluation (the
    files are checked against its manifest first); only the language model and its tokenizer
    are packed and measured.

    Raises:
        ShippedModelError: the packed models exceed the size limit
            (:data:`~policies.defaults.store.SIZE_LIMIT_BYTES`), or the kept folder is damaged.
    """
    from tqdm import tqdm

    from haoi_envs.data.manifest import load_manifest
    from policies.checkpoints import sha256_of
    from policies.imitation.evaluate import evaluate

    t0 = time.perf_counter()
    kept = _kept(cfg)
    cats = list(kept["imitation"]) if kept is not None else list(cfg.imitation)
    written = [] if kept is not None else cats  # the policies this pack writes and measures
    out = Path(cfg.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    splits = load_manifest(cfg.data).splits
    records, specs = _sample(cfg, list(splits))
    steps = tqdm(total=5, desc="pack", unit="step", disable=not progress)
    # 1. the original runs' numbers (a kept policy's are those recorded with it)
    from policies.imitation.checkpoint import load_policy
    from policies.lm.policy import TokenPolicy

    src_tp = TokenPolicy.load(cfg.lm)
    if kept is None:
        src_pols = {c: load_policy(r)[0] for c, r in cfg.imitation.items()}
        original = smp.measure(src_tp, src_pols, records, specs)
    else:
        original = smp.measure(src_tp, {}, records, specs)
        original["policy_success"] = kept["sample"]["original"]["policy_success"]
    steps.update()
    # 2. packed copies, fp16 first
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    if kept is None:
        half = {"lm": cfg.half, **{c: cfg.half for c in cats}}
    else:
        half = {**kept["fp16"], "lm": cfg.half}
    _write_lm(cfg.lm, tmp / store.LM_DIR, half["lm"])
    if kept is None:
        for c, r in cfg.imitation.items():
            _write_policy(r, tmp / store.IMITATION_DIR / c, half[c])
    else:
        shutil.copytree(
            store.models_dir(cfg.keep_policies) / store.IMITATION_DIR, tmp / store.IMITATION_DIR
        )
    (tmp / store.SAMPLE_DIR).mkdir()
    smp.save_records(tmp / store.SAMPLE_DIR / store.SAMPLE_SEQUENCES, records)
    episodes = tmp / store.SAMPLE_DIR / store.SAMPLE_EPISODES
    if kept is None:
        smp.save_episodes(episodes, [s for c in cats for s in specs[c]])
    else:
        shutil.copyfile(store.sample_path(store.SAMPLE_EPISODES, cfg.keep_policies), episodes)
    shutil.copyfile(cfg.recipe, tmp / store.RECIPE_FILE)

    def measure_packed() -> tuple[dict, dict]:
        tp, pols = _load(tmp, written)
        m = smp.measure(tp, pols, records, specs)
        if kept is not None:
            m["policy_success"] = kept["sample"]["packed"]["policy_success"]
        return m, pols

    packed, pols = measure_packed()
    steps.update()
    # 3. a model whose numbers moved beyond tolerance keeps fp32
    moved = smp.compare(original, packed)
    if cfg.half and moved:
        if any(m.startswith(("tokenizer", "language")) for m in moved):
            shutil.rmtree(tmp / store.LM_DIR)
            _write_lm(cfg.lm, tmp / store.LM_DIR, False)
            half["lm"] = False
        for c in written:
            if any(m.startswith(f"imitation policy {c}:") for m in moved):
                _write_policy(cfg.imitation[c], tmp / store.IMITATION_DIR / c, False)
                half[c] = False
        packed, pols = measure_packed()
    steps.update()
    # 4. the held-out evaluation of the packed policies (the card's numbers)
    held_out: dict[str, dict] = {}
    if kept is None:
        for row in evaluate_policies(pols, str(cfg.demos), cfg.policy_eval_episodes, evaluate):
            held_out[row["category"]] = row
    else:
        held_out = kept["held_out"]["imitation"]
    steps.update()
    # 5. manifest and card
    files: dict[str, dict[str, Any]] = {}
    for p in sorted(tmp.rglob("*")):
        if p.is_file():
            files[p.relative_to(tmp).as_posix()] = {
                "sha256": sha256_of(p),
                "bytes": p.stat().st_size,
            }
    total = sum(f["bytes"] for f in files.values())
    if total > store.SIZE_LIMIT_BYTES:
        shutil.rmtree(tmp, ignore_errors=True)
        raise store.ShippedModelError(
            f"the packed models weigh {total / 2**20:.1f} MiB, over the "
            f"{store.SIZE_LIMIT_BYTES / 2**20:.0f} MiB limit"
        )
    sources: dict[str, Any]
    if kept is None:
        sources = {
            "imitation": {c: os.path.abspath(r) for c, r in cfg.imitation.items()},
            "demos": os.path.abspath(str(cfg.demos)),
        }
    else:
        sources = {
            "imitation": kept["sources"]["imitation"],
            "demos": kept["sources"]["demos"],
            "policies_kept_from": {
                "folder": os.path.abspath(str(cfg.keep_policies)),
                "packed_at_commit": kept["packed_at_commit"],
            },
        }
    manifest = {
        "format": store.FORMAT,
        "format_version": store.FORMAT_VERSION,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "packed_at_commit": commit_id(),
        "sources": {"lm": os.path.abspath(cfg.lm), "data": os.path.abspath(cfg.data), **sources},
        "fp16": half,
        "imitation": {c: {"env_id": _env_id(c)} for c in cats},
        "test_instances": {c: s["test"] for c, s in splits.items()},
        "sample": {
            "sequences": len(records),
            "episodes": {c: len(specs[c]) for c in cats},
            "original": original,
            "packed": packed,
            "tolerances": smp.TOLERANCES,
        },
        "held_out": {"imitation": held_out, "lm": _eval_rows(cfg.eval_report, cfg.eval_row)},
        "bytes": total,
        "files": files,
        "seconds": round(time.perf_counter() - t0, 1),
    }
    write_card_and_manifest(tmp, manifest)
    for p in [tmp, *tmp.rglob("*")]:
        apply_umask(p, directory=p.is_dir())
    old = out.parent / f".{out.name}.old-{os.getpid()}"
    if out.exists():
        os.replace(out, old)
    os.replace(tmp, out)
    shutil.rmtree(old, ignore_errors=True)
    steps.update()
    steps.close()
    return manifest


def _env_id(category: str) -> str:
    from haoi_envs.envs.registration import env_id

    return env_id(category, "Shadow")


def evaluate_policies(pols: dict, demos: str, episodes: int, evaluate) -> list[dict]:
    """Each policy on its category's held-out (test-split) episodes: rate, Wilson interval."""
    out = []
    for c, p in pols.items():
        (r,) = evaluate(p, demos, "test", [c], episodes)
        lo, hi = r.interval
        out.append(
            {
                "category": c,
                "successes": r.successes,
                "episodes": r.episodes,
                "rate": r.rate,
                "interval": [lo, hi],
                "expert_successes": r.expert_successes,
                "instances": list(r.instances),
            }
        )
    return out
