"""``haoi demo``'s ``transfer`` stage: the generated sequence on the ShadowHand, with physics.

Reads ``generated.npz`` (the ``propose`` stage's), retargets it to the ShadowHand in the object's
frame (:class:`~robots.retarget.Retargeter`, scale 1, the object's geoms in the IK model), and
tracks the retargeted frames in ``haoi_envs/<Category>-Shadow-v0`` with the demonstrations'
tracking expert (:func:`robots.demos.builder.track_refined`, so with the builder's
physics-aware refinements where the first retargeting loses the object): the object moves
only through contact. Writes ``retargeted.npz`` and ``episode.json`` (the episode's spec, which
the ``policy`` stage restarts). See :mod:`haoi_envs.demo_stages`.
"""

from __future__ import annotations

import json

import numpy as np

from haoi_envs.demo_stages import (
    EPISODE_FILE,
    GENERATED_FILE,
    RETARGETED_FILE,
    VIEW_BOUNDS,
    DemoRequest,
    EnvRecorder,
    StageResult,
    span,
)
from haoi_envs.errors import InvalidArgumentError

TITLE = "ShadowHand, retargeted replay"


def _record(path: str) -> dict:
    try:
        with np.load(path, allow_pickle=False) as z:
            g = {k: z[k] for k in z.files}
    except (OSError, ValueError) as e:
        raise InvalidArgumentError(f"{path!r} is not a generated sequence ({e})") from None
    need = (
        "hand_rot",
        "hand_pose",
        "hand_trans",
        "hand_shape",
        "keypoints",
        "object_q",
        "joint",
        "start",
        "goal",
        "task",
        "instruction",
        "timestep",
        "category",
        "instance",
        "variant",
    )
    missing = [k for k in need if k not in g]
    if missing:
        raise InvalidArgumentError(f"{path!r} lacks {missing} (write it with the propose stage)")
    rec = {k: (g[k].item() if g[k].ndim == 0 else g[k]) for k in need}
    return rec


def transfer(request: DemoRequest) -> StageResult:
    """Runs the stage; writes ``retargeted.npz`` and ``episode.json``."""
    from haoi_envs.objects import make_object
    from robots.demos.builder import track_refined
    from robots.demos.config import DemoBuildConfig

    rec = _record(request.path(GENERATED_FILE))
    obj = make_object(
        str(rec["category"]), int(rec["instance"]), variant=str(rec["variant"]) or None
    )
    start, goal = np.asarray(rec["start"], float), np.asarray(rec["goal"], float)
    j = int(rec["joint"])
    # Frame the object at its start and goal, and the hand's path (source keypoints).
    view = span(obj.bounds(start), obj.bounds(goal), _hand_path(rec))
    cfg = DemoBuildConfig(data="", out=request.out)
    recorders: list[EnvRecorder] = []

    def recorder() -> EnvRecorder:
        """A fresh recording for each attempt (the refinements'). The one before it is kept (a
        refused attempt returns the previous one); older ones are freed."""
        for old in recorders[:-1]:
            old.close()
            old.frames.clear()
        recorders.append(EnvRecorder(request.size, view))
        return recorders[-1]

    try:
        ep = track_refined(rec, 0, "demo", cfg, on_attempt=recorder)
    finally:
        for r in recorders:
            r.close()
    frames = ep["on_step"]  # the recording of the attempt returned
    result, spec = ep["result"], ep["spec"]
    result.save(request.path(RETARGETED_FILE))
    spec = spec.replace(extra={**spec.extra, VIEW_BOUNDS: frames.bounds.tolist()})
    from haoi_envs.data.shard import atomic_write_json

    atomic_write_json(request.path(EPISODE_FILE), json.loads(spec.to_json()))
    u = 180.0 / np.pi if obj.joints[j].type == "revolute" else 100.0
    reached = frames.object_q[-1][j] if frames.object_q else start[j]
    err = result.group_errors()["all"]["mean"]
    metrics = {
        "success": bool(spec.kept),
        "reached": float(reached * u),
        "target": float(goal[j] * u),
        "retarget_error_mm": round(1000.0 * err, 2),
        "retarget_ms_per_frame": round(float(ep["retarget_ms_per_frame"]), 3),
        "retarget_attempts": int(spec.extra["attempts"]),
        "steps": len(ep["actions"]),
    }
    note = "" if spec.kept else "the object did not follow"
    return StageResult(TITLE, np.asarray(frames.frames), frames.dt, metrics, note)


def _hand_path(rec: dict) -> np.ndarray:
    """(T*21, 3) the source hand's keypoints, m."""
    return np.asarray(rec["keypoints"], dtype=np.float64).reshape(-1, 3)
