"""``haoi demo``'s ``policy`` stage: the shipped imitation policy runs the ShadowHand episode.

Reads ``episode.json`` (the ``transfer`` stage's episode spec: object, start, goal, the hand's
first configuration) and runs the category's shipped DAgger policy (:mod:`policies.defaults`)
closed-loop from the same start, with mean actions. Categories without a shipped policy give an
empty panel with a note. See :mod:`haoi_envs.demo_stages`.
"""

from __future__ import annotations

import numpy as np

from haoi_envs.demo_format import EpisodeSpec
from haoi_envs.demo_stages import (
    EPISODE_FILE,
    VIEW_BOUNDS,
    DemoRequest,
    EnvRecorder,
    StageResult,
)

TITLE = "ShadowHand, learned policy"


def run_policy(request: DemoRequest) -> StageResult:
    """Runs the stage."""
    from pathlib import Path

    from policies.defaults import default_imitation_policy
    from policies.imitation.rollout import run_episode

    spec = EpisodeSpec.from_json(Path(request.path(EPISODE_FILE)).read_text())
    policy = default_imitation_policy(spec.category, request.models)
    if policy is None:
        note = f"no imitation policy ships for {spec.category}"
        return StageResult(TITLE, np.zeros((0, 1, 1, 3), np.uint8), 1.0, {"success": None}, note)
    bounds = spec.extra.get(VIEW_BOUNDS)
    rec = EnvRecorder(request.size, np.asarray(bounds) if bounds is not None else _bounds(spec))
    try:
        r = run_episode(policy, spec, on_step=rec)
    finally:
        rec.close()
    j = int(spec.env_kwargs.get("joint", 0))
    u = 180.0 / np.pi if _revolute(spec) else 100.0
    reached = rec.object_q[-1][j] if rec.object_q else spec.start[j]
    metrics = {
        "success": bool(r.success),
        "reached": float(reached * u),
        "target": float(spec.goal[j] * u),
        "steps": int(r.steps),
    }
    note = "" if r.success else "the policy did not reach the target"
    return StageResult(TITLE, np.asarray(rec.frames), rec.dt, metrics, note)


def _object(spec: EpisodeSpec):
    from haoi_envs.objects import make_object

    kw = spec.env_kwargs
    return make_object(spec.category, int(kw.get("instance", 0)), variant=kw.get("variant") or None)


def _revolute(spec: EpisodeSpec) -> bool:
    return _object(spec).joints[int(spec.env_kwargs.get("joint", 0))].type == "revolute"


def _bounds(spec: EpisodeSpec) -> np.ndarray:
    lo, hi = _object(spec).bounds(np.asarray(spec.start))
    return np.stack([lo - 0.1, hi + 0.1])
