"""The stages of ``haoi demo`` and the files they pass to each other.

``haoi demo "Open the laptop's screen to 90 degrees"`` runs three stages, each contributed by the
package that owns it through the ``haoi.demo_stages`` entry-point group (so this package imports
neither ``policies`` nor ``robots``):

=========  =======================================  =====================================
stage      what it does                              writes into the output folder
=========  =======================================  =====================================
propose    the default tokenizer + language model    ``generated.npz`` (dataset-format
           propose sequences; the first that moves   arrays and meta of the kept sequence)
           the joint to the instructed target under
           physics is kept (``policies``)
transfer   retargets it to the ShadowHand in the     ``retargeted.npz`` (a retargeting
           object's frame and tracks it with physics result), ``episode.json`` (the
           in ``<Category>-Shadow-v0`` (``robots``)  episode's :class:`EpisodeSpec`)
policy     the default imitation policy of the       nothing
           category runs the same episode
           closed-loop (``policies``)
=========  =======================================  =====================================

Each stage is a function ``stage(request: DemoRequest) -> StageResult``; it reads what earlier
stages wrote from ``request.out``. Its result carries one video panel (frames and their period)
and the metrics of the panel; :func:`compose_panels` lays the panels side by side.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import Any

import numpy as np

from haoi_envs.errors import HaoiError

STAGE_GROUP = "haoi.demo_stages"
"""Entry-point group of the stages."""
STAGES = ("propose", "transfer", "policy")
"""The stages, in the order they run."""
GENERATED_FILE = "generated.npz"
"""The kept generated sequence (``policies.lm.policy.GeneratedSequence.save``)."""
RETARGETED_FILE = "retargeted.npz"
"""Its ShadowHand retargeting (``robots.retarget.RetargetResult.save``)."""
EPISODE_FILE = "episode.json"
"""The ShadowHand episode of the sequence (:class:`haoi_envs.demo_format.EpisodeSpec` JSON)."""
VIDEO_FILE = "demo.mp4"
METRICS_FILE = "metrics.json"
VIEW_BOUNDS = "view_bounds"
"""Key, in the episode spec's ``extra``, of the (2, 3) box the ShadowHand panels frame, m."""
VIEW = (205.0, -30.0)
"""Camera azimuth and elevation, degrees, of every panel (in front of the object, a little to
the side, looking down)."""


@dataclass(frozen=True)
class DemoRequest:
    """What ``haoi demo`` was asked.

    Attributes:
        instruction: the sentence, e.g. "Open the laptop's screen to 90 degrees.".
        out: the output folder (stages read and write their files here).
        category: the object category (``None``: read from the instruction).
        instance: the object instance (``None``: the first held-out instance of the default
            models' training build).
        variant: the object variant (``None``: the instance's).
        seed: seed of the proposals.
        proposals: sequences proposed before giving up on the physics check (16: on the
            held-out laptop every seed of 0-7 then has one that passes; 8 left seeds 2 and 6
            without).
        size: panel width and height, pixels.
        models: a models folder other than the shipped one (``None``: shipped).
    """

    instruction: str
    out: str
    category: str | None = None
    instance: int | None = None
    variant: str | None = None
    seed: int = 0
    proposals: int = 16
    size: int = 320
    models: str | None = None

    def path(self, name: str) -> str:
        """A file of the output folder."""
        return os.path.join(self.out, name)


@dataclass(frozen=True)
class StageResult:
    """One stage's panel and metrics.

    Attributes:
        title: the panel's label, e.g. ``"MANO-like, generated"``.
        frames: (T, H, W, 3) uint8 images (empty when the stage had nothing to show).
        period: seconds between frames.
        metrics: JSON values (``success`` among them).
        note: a line for the terminal (why a panel is empty, for instance).
    """

    title: str
    frames: np.ndarray
    period: float
    metrics: dict = field(default_factory=dict)
    note: str = ""


class DemoStageError(HaoiError):
    """A stage that is not installed or cannot run."""


def load_stage(name: str) -> Callable[[DemoRequest], StageResult]:
    """The installed stage of that name.

    Raises:
        DemoStageError: no such stage installed (naming the installed ones).
    """
    found = {ep.name: ep for ep in entry_points(group=STAGE_GROUP)}
    if name not in found:
        raise DemoStageError(
            f"no demo stage {name!r} installed (group {STAGE_GROUP!r}; installed: "
            f"{', '.join(sorted(found)) or 'none'}); reinstall haoi with `pip install -e .`"
        )
    return found[name].load()


def timeline(results: Sequence[StageResult], fps: float, speed: float, hold_s: float) -> list:
    """For each output frame, the frame index shown by each panel.

    Panels play at ``speed`` times real time from the same start; a panel that ends holds its
    last frame, and the video holds the end for ``hold_s`` seconds.

    Returns:
        A list of per-panel index tuples.
    """
    durations = [len(r.frames) * r.period for r in results if len(r.frames)]
    total = (max(durations) if durations else 0.0) / speed + hold_s
    n = max(1, round(total * fps))
    out = []
    for k in range(n):
        t = k / fps * speed
        out.append(
            tuple(
                min(len(r.frames) - 1, int(t / r.period + 1e-9)) if len(r.frames) else -1
                for r in results
            )
        )
    return out


def compose_panels(
    results: Sequence[StageResult],
    title: str,
    fps: float = 25.0,
    speed: float = 0.5,
    hold_s: float = 1.5,
) -> np.ndarray:
    """The side-by-side video: each panel labelled above, the title (instruction) on top.

    Args:
        results: the stages' results, left to right; a panel without frames is shown grey
            with its note.
        title: the text over all panels.
        fps: frames per second of the video.
        speed: playback speed (0.5: half speed, so a one-second motion can be followed).
        hold_s: seconds the end is held.

    Returns:
        (N, H, W, 3) uint8 frames.
    """
    from haoi_envs.data.replay import caption_lines, draw_caption

    size = max((r.frames.shape[1:3] for r in results if len(r.frames)), default=(240, 240))
    h, w = size
    lines = max(caption_lines(w, r.title, r.note, LABEL_FONT_FRACTION) for r in results)
    labelled = []
    for r in results:
        frames = r.frames if len(r.frames) else _blank(h, w)
        labelled.append(draw_caption(frames, r.title, r.note, "above", lines, LABEL_FONT_FRACTION))
    ph = max(f.shape[1] for f in labelled)
    labelled = [_pad_to(f, ph) for f in labelled]
    gap = np.full((ph, 4, 3), 255, np.uint8)
    rows = []
    for idx in timeline(results, fps, speed, hold_s):
        parts = []
        for k, i in enumerate(idx):
            parts += [labelled[k][max(i, 0)], gap]
        rows.append(np.concatenate(parts[:-1], axis=1))
    video = draw_caption(np.stack(rows), title, "", where="above", font_fraction=0.025)
    return _pad_multiple(video, VIDEO_BLOCK)


LABEL_FONT_FRACTION = 0.055
"""Panel label font size over the panel width."""
VIDEO_BLOCK = 16
"""Video frames are padded (white) to multiples of this many pixels, as H.264 encoders want."""


def _pad_multiple(frames: np.ndarray, k: int) -> np.ndarray:
    n, h, w, c = frames.shape
    H, W = -(-h // k) * k, -(-w // k) * k
    if (H, W) == (h, w):
        return frames
    out = np.full((n, H, W, c), 255, np.uint8)
    out[:, :h, :w] = frames
    return out


def _blank(h: int, w: int) -> np.ndarray:
    return np.full((1, h, w, 3), 200, np.uint8)


def _pad_to(frames: np.ndarray, height: int) -> np.ndarray:
    if frames.shape[1] == height:
        return frames
    pad = np.full((frames.shape[0], height - frames.shape[1], *frames.shape[2:]), 255, np.uint8)
    return np.concatenate([frames, pad], axis=1)


def framing_camera(bounds: np.ndarray, view: tuple[float, float] = VIEW, zoom: float = 1.4):
    """The panels' camera: the box ``bounds`` (2, 3) m seen from :data:`VIEW`."""
    from haoi_envs.render import look_at_camera

    return look_at_camera(np.asarray(bounds), azimuth=view[0], elevation=view[1], zoom=zoom)


def span(*boxes: np.ndarray) -> np.ndarray:
    """(2, 3) the box around boxes (2, 3) and point sets (N, 3)."""
    pts = np.concatenate([np.asarray(b, dtype=np.float64).reshape(-1, 3) for b in boxes])
    return np.stack([pts.min(0), pts.max(0)])


class EnvRecorder:
    """An ``on_step`` hook that renders an env from the panels' camera and reads its object.

    Args:
        size: image width and height, pixels.
        bounds: (2, 3) the box to frame, m.

    Attributes:
        frames: the rendered (H, W, 3) uint8 images.
        object_q: (J,) the object's joint values at each call.
        dt: seconds per env step (read at the first call).
    """

    def __init__(self, size: int, bounds: np.ndarray):
        self.size, self.bounds = int(size), np.asarray(bounds, dtype=np.float64)
        self.frames: list[np.ndarray] = []
        self.object_q: list[np.ndarray] = []
        self.dt = 0.0
        self._renderer: Any = None  # a haoi_envs.render.SceneRenderer once called
        self._camera: Any = None

    def __call__(self, env) -> None:
        from haoi_envs.render import SceneRenderer

        u = env.unwrapped
        if self._renderer is None:
            self._renderer = SceneRenderer(u.model, self.size, self.size)
            self._camera = framing_camera(self.bounds)
            self.dt = float(u.model.opt.timestep) * u.frame_skip
        self.frames.append(self._renderer.render(u.data, self._camera))
        self.object_q.append(np.array(u.scene.object_q(u.data)))

    def close(self) -> None:
        """Frees the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
