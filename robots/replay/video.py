"""Rendering a retargeted ShadowHand sequence to MP4 or GIF, optionally beside its source hand."""

from __future__ import annotations

import itertools
import os

import mujoco
import numpy as np
from tqdm import tqdm

from haoi_envs.constants import FINGER_KEYPOINTS
from haoi_envs.errors import InvalidArgumentError
from haoi_envs.gl_backend import ensure_gl_backend
from haoi_envs.mjcf import OBJECT_PREFIX
from haoi_envs.model_names import joint_qpos_adr
from haoi_envs.render import SceneRenderer, look_at_camera
from haoi_envs.scene import SceneElement, compose_model
from haoi_envs.video import write_video
from robots.shadow.model import build_shadow_scene

MARKER_RGBA = np.array([0.1, 0.6, 1.0, 0.9], dtype=np.float32)
"""Colour of the target keypoint markers drawn over the robot."""


def _draw_markers(scene: mujoco.MjvScene, points: np.ndarray, radius: float = 0.005) -> None:
    """Adds spheres at points and bones between them to a rendered scene (MANO-21 skeleton)."""
    eye = np.eye(3).ravel()
    for p in points:
        if scene.ngeom >= scene.maxgeom or not np.isfinite(p).all():
            continue
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0, 0]), p, eye,
                            MARKER_RGBA)  # fmt: skip
        scene.ngeom += 1
    for chain in FINGER_KEYPOINTS.values():
        idx = (0, *chain)
        for a, b in itertools.pairwise(idx):
            if scene.ngeom >= scene.maxgeom:
                return
            pa, pb = points[a], points[b]
            if not (np.isfinite(pa).all() and np.isfinite(pb).all()):
                continue
            g = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), eye,
                                MARKER_RGBA)  # fmt: skip
            mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, radius * 0.5, pa, pb)
            scene.ngeom += 1


def render_retargeted(
    result,
    out: str | os.PathLike,
    *,
    obj=None,
    object_q: np.ndarray | None = None,
    source_qpos: np.ndarray | None = None,
    show_targets: bool = True,
    size: int = 480,
    fps: float = 30.0,
    progress: bool = True,
) -> str:
    """Renders a retargeted sequence offscreen to a video.

    Args:
        result: a :class:`robots.retarget.RetargetResult` (or anything with ``qpos``,
            ``joint_names``, ``target_keypoints``).
        out: ``.mp4`` or ``.gif`` path.
        obj: optional articulated object in the scene (the trajectory is in its frame).
        object_q: (T, J) object joint values per frame (rad or m); default: held at closed.
        source_qpos: (T, 27) MANO-like hand qpos (``haoi_envs.hand.params_to_qpos``) to render
            side by side with the robot.
        show_targets: draw the target keypoints (blue skeleton) over the robot.
        size: height of each panel, pixels (panels are square).
        fps: frames per second of the video.
        progress: show a progress bar.

    Returns:
        The video path.
    """
    ensure_gl_backend()
    elements: list[SceneElement] = [obj.to_element(OBJECT_PREFIX)] if obj is not None else []
    model, _ = build_shadow_scene(elements)
    data = mujoco.MjData(model)
    hand_adr = joint_qpos_adr(model, result.joint_names)
    obj_adr = (
        joint_qpos_adr(model, [OBJECT_PREFIX + j.name for j in obj.joints])
        if obj is not None
        else None
    )
    T = int(result.qpos.shape[0])
    if object_q is not None and (obj is None or np.shape(object_q)[0] != T):
        raise InvalidArgumentError(
            f"object_q needs an object and {T} frames, got shape {np.shape(object_q)}"
        )
    targets = np.asarray(result.target_keypoints)
    pts = targets[np.isfinite(targets).all(axis=(1, 2))].reshape(-1, 3)
    lo, hi = pts.min(0) - 0.05, pts.max(0) + 0.05
    if obj is not None:
        b = obj.bounds(None)
        lo, hi = np.minimum(lo, b[0]), np.maximum(hi, b[1])
    cam = look_at_camera(np.stack([lo, hi]), zoom=0.9)
    r = SceneRenderer(model, size, size)
    src = None
    if source_qpos is not None:
        from haoi_envs.hand import build_hand_element

        element, hand = build_hand_element()
        smodel = compose_model([*elements, element])
        sdata = mujoco.MjData(smodel)
        s_adr = joint_qpos_adr(smodel, [*hand.wrist_joint_names, *hand.finger_joint_names])
        s_obj = (
            joint_qpos_adr(smodel, [OBJECT_PREFIX + j.name for j in obj.joints])
            if obj is not None
            else None
        )
        src = (SceneRenderer(smodel, size, size), smodel, sdata, s_adr, s_obj)
    frames = []
    for t in tqdm(range(T), desc="rendering", unit="frame", disable=not progress):
        data.qpos[hand_adr] = result.qpos[t]
        if obj_adr is not None and object_q is not None:
            data.qpos[obj_adr] = object_q[t]
        mujoco.mj_kinematics(model, data)
        marks = (lambda scene, p=targets[t]: _draw_markers(scene, p)) if show_targets else None
        img = r.render(data, cam, decorate=marks)
        if src is not None and source_qpos is not None:  # src is made only with source_qpos
            sr, sm, sd, sa, so = src
            sd.qpos[sa] = source_qpos[t]
            if so is not None and object_q is not None:
                sd.qpos[so] = object_q[t]
            mujoco.mj_kinematics(sm, sd)
            img = np.concatenate([sr.render(sd, cam), img], axis=1)
        frames.append(img)
    r.close()
    if src is not None:
        src[0].close()
    return write_video(out, frames, fps=fps)
