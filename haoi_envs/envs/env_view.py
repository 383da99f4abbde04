"""An environment's pictures: offscreen frames (``render_mode="rgb_array"``) and the passive
``mujoco.viewer`` (``"human"``)."""

from __future__ import annotations

import os
from typing import Any

import mujoco
import numpy as np

from haoi_envs.errors import InvalidChoiceError


class EnvView:
    """Renders one model's states; the camera frames the object and the hand at the first frame.

    Args:
        model: the scene's model.
        width: frame width, pixels.
        height: frame height, pixels.
        zoom: the camera's zoom on the framed box (``look_at_camera``).
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, zoom: float = 1.3):
        self.model, self.width, self.height, self.zoom = model, width, height, zoom
        self._renderer: Any = None  # a haoi_envs.render.SceneRenderer, made on the first frame
        self._camera: Any = None
        self._viewer: Any = None

    def frame(self, data: mujoco.MjData, bounds: np.ndarray, hand: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 picture of ``data``; the first call aims the camera at the object's
        ``bounds`` (2, 3) and the hand's points ``hand`` (N, 3), m."""
        from haoi_envs.render import SceneRenderer, look_at_camera

        if self._renderer is None:
            self._renderer = SceneRenderer(self.model, self.width, self.height)
            lo, hi = np.minimum(bounds[0], hand.min(0)), np.maximum(bounds[1], hand.max(0))
            self._camera = look_at_camera(np.stack([lo, hi]), zoom=self.zoom)
        return self._renderer.render(data, self._camera)

    def show(self, data: mujoco.MjData) -> None:
        """Syncs the passive viewer with ``data`` (opened on the first call).

        Raises:
            InvalidChoiceError: no display to open it on.
        """
        if self._viewer is None:
            if not os.environ.get("DISPLAY") and os.name != "nt":
                raise InvalidChoiceError(
                    "render_mode without a display", "human", ["rgb_array", None]
                )
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(self.model, data)
        self._viewer.sync()

    def close(self) -> None:
        """Frees the renderer and closes the viewer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
