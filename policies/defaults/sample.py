"""The held-out sample shipped with the default models, and the numbers measured on it.

The sample is a few test-split sequences per category (unseen object instances) and a few
test-split imitation episodes. Three numbers are recorded on it when the models are packed, and
reproduced by ``haoi models verify`` and the tests:

- ``tokenizer_mpjpe_mm``: mean keypoint error of the sequences encoded and decoded, mm;
- ``lm_physics``: greedy generations for the sequences' instructions and objects that, replayed
  with physics (the object moved only through contact), reach the instructed joint target;
- ``policy_success``: imitation episodes (mean actions) that reach the target, per category.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from haoi_envs.data.schema import SequenceRecord
from haoi_envs.demo_format import EpisodeSpec

TOLERANCES = {
    "tokenizer_mpjpe_mm": 0.5,
    "lm_physics_successes": 2,
    "policy_successes": 2,
}
"""How far a reproduced number may be from the recorded one: mm, and sequences or episodes (per
category for the policies). Float rounding (fp16 weights, another CPU's kernels) moves them a
little; a wrong or damaged model moves them far more."""


def save_records(path: str | os.PathLike, records: Sequence[SequenceRecord]) -> None:
    """Writes sequences as one ``.npz`` (``"<i>/<field>"`` keys; numbers and strings only)."""
    from haoi_envs.atomic import atomic_savez

    arrays = {}
    for i, r in enumerate(records):
        for f in dataclasses.fields(r):
            arrays[f"{i}/{f.name}"] = np.asarray(getattr(r, f.name))
    atomic_savez(path, arrays, compressed=True)


def load_records(path: str | os.PathLike) -> list[SequenceRecord]:
    """Reads :func:`save_records` output (no pickle)."""
    fields = {f.name: f for f in dataclasses.fields(SequenceRecord)}
    with np.load(os.fspath(path), allow_pickle=False) as z:
        rows: dict[int, dict] = {}
        for key in z.files:
            i, name = key.split("/", 1)
            v = z[key]
            if v.ndim == 0:
                v = v.item()
            rows.setdefault(int(i), {})[name] = v
    return [
        SequenceRecord(**{k: v for k, v in rows[i].items() if k in fields}) for i in sorted(rows)
    ]


def save_episodes(path: str | os.PathLike, specs: Iterable[EpisodeSpec]) -> None:
    """Writes episode specs, one JSON a line (atomic)."""
    from policies.checkpoints import write_text_atomic

    write_text_atomic(path, "".join(s.to_json() + "\n" for s in specs))


def load_episodes(path: str | os.PathLike) -> list[EpisodeSpec]:
    """Reads :func:`save_episodes` output."""
    text = Path(path).read_text()
    return [EpisodeSpec.from_json(line) for line in text.splitlines() if line.strip()]


def _object(record: SequenceRecord):
    from haoi_envs.objects import make_object

    return make_object(record.category, int(record.instance), variant=record.variant or None)


def tokenizer_mpjpe_mm(tokenizer, records: Sequence[SequenceRecord]) -> float:
    """Mean over the sequences of the mean keypoint error after encoding and decoding, mm."""
    from policies.tokenizer.reconstruction import reconstruct_sequence

    errs = [float(reconstruct_sequence(tokenizer, r, _object(r)).mpjpe_mm.mean()) for r in records]
    return float(np.mean(errs))


def lm_physics(policy, records: Sequence[SequenceRecord]) -> dict:
    """Greedy generation for each sequence's instruction, object and motion start
    (:func:`haoi_envs.data.schema.motion_start`), checked with physics.

    Returns:
        ``successes``, ``n``, and ``per_category`` successes.
    """
    from haoi_envs.data.schema import motion_start
    from policies.lm.physics_check import physics_check
    from policies.lm.policy import PLAN_SAMPLING

    ok, per = 0, dict[str, int]()
    for r in records:
        obj = _object(r)
        j = int(r.joint)
        seq = policy.propose(
            r.instruction,
            obj,
            n=1,
            seed=0,
            joint=j,
            q_start=motion_start(r),  # the state its instruction describes the motion from
            sampling=PLAN_SAMPLING,
        )[0]
        check = physics_check(
            seq.as_dict(), r.category, int(r.instance), r.variant or None, float(r.goal[j])
        )
        ok += check.success
        per[r.category] = per.get(r.category, 0) + int(check.success)
    return {"successes": int(ok), "n": len(records), "per_category": per}


def policy_success(policy, specs: Sequence[EpisodeSpec]) -> dict:
    """Episodes of the specs (restarted from their start) that the policy finishes.

    Returns:
        ``successes`` and ``n``.
    """
    from policies.imitation.rollout import run_episode

    ok = sum(bool(run_episode(policy, s).success) for s in specs)
    return {"successes": int(ok), "n": len(specs)}


def compare(recorded: dict, measured: dict) -> list[str]:
    """Numbers of ``measured`` outside the tolerance of ``recorded`` (one line each)."""
    out = []
    if "tokenizer_mpjpe_mm" in recorded:
        a, b = recorded["tokenizer_mpjpe_mm"], measured["tokenizer_mpjpe_mm"]
        if abs(a - b) > TOLERANCES["tokenizer_mpjpe_mm"]:
            out.append(f"tokenizer MPJPE {b:.2f} mm, recorded {a:.2f} mm")
    if "lm_physics" in recorded:
        a, b = recorded["lm_physics"]["successes"], measured["lm_physics"]["successes"]
        if abs(a - b) > TOLERANCES["lm_physics_successes"]:
            n = recorded["lm_physics"]["n"]
            out.append(f"language model physics successes {b}/{n}, recorded {a}/{n}")
    for c, rec in recorded.get("policy_success", {}).items():
        got = measured.get("policy_success", {}).get(c)
        if got is None:
            out.append(f"imitation policy {c}: not measured")
        elif abs(rec["successes"] - got["successes"]) > TOLERANCES["policy_successes"]:
            out.append(
                f"imitation policy {c}: {got['successes']}/{rec['n']} episodes, recorded "
                f"{rec['successes']}/{rec['n']}"
            )
    return out


def measure(token_policy, policies: dict, records, specs: dict[str, list[EpisodeSpec]]) -> dict:
    """The sample's numbers for a token policy (its tokenizer too) and imitation policies."""
    return {
        "tokenizer_mpjpe_mm": tokenizer_mpjpe_mm(token_policy.tokenizer, records),
        "lm_physics": lm_physics(token_policy, records),
        "policy_success": {c: policy_success(p, specs[c]) for c, p in policies.items()},
    }


def episodes_by_category(specs: Iterable[EpisodeSpec]) -> dict[str, list[EpisodeSpec]]:
    """Specs grouped by category, in their order."""
    out: dict[str, list[EpisodeSpec]] = {}
    for s in specs:
        out.setdefault(s.category, []).append(s)
    return out


def dumps(numbers: dict) -> str:
    """The numbers as sorted JSON."""
    return json.dumps(numbers, sort_keys=True, indent=1)
