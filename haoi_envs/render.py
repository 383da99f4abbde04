"""Offscreen rendering of MuJoCo scenes (``MUJOCO_GL=egl`` works without a display).

Shadows and reflections are turned off: about 4x faster on the CPU, and the pictures stay clear.
MuJoCo's default visual groups apply: skins (the MANO-like hand's mesh) are drawn and geoms in
:data:`~haoi_envs.mjcf.COLLISION_GEOM_GROUP` (collision geoms a skin stands in for) are not, unless
:class:`SceneRenderer` is asked to ``show_collision``.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import mujoco
import numpy as np

from haoi_envs.errors import HaoiError
from haoi_envs.gl_backend import ensure_gl_backend
from haoi_envs.mjcf import OBJECT_PREFIX


def look_at_camera(
    bounds: np.ndarray, azimuth: float = 145.0, elevation: float = -25.0, zoom: float = 1.9
) -> mujoco.MjvCamera:
    """A free camera that frames an axis-aligned box.

    Args:
        bounds: (2, 3) lower and upper corners, metres.
        azimuth: degrees about the world z axis.
        elevation: degrees (negative looks down).
        zoom: distance as a multiple of the box diagonal.
    """
    bounds = np.asarray(bounds, dtype=np.float64)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = bounds.mean(axis=0)
    cam.distance = float(zoom * max(float(np.linalg.norm(bounds[1] - bounds[0])), 0.05))
    cam.azimuth = azimuth
    cam.elevation = elevation
    return cam


class SceneRenderer:
    """An offscreen renderer for one model.

    Args:
        model: the compiled model.
        width: image width, pixels.
        height: image height, pixels.
        show_collision: draw the geoms of :data:`~haoi_envs.mjcf.COLLISION_GEOM_GROUP` and no
            skins, so a skinned hand shows its collision geoms (debugging).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int = 480,
        height: int = 480,
        *,
        show_collision: bool = False,
    ):
        ensure_gl_backend()
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as e:
            raise HaoiError(
                f"offscreen rendering failed ({e}); set MUJOCO_GL=egl (or osmesa) and retry"
            ) from e
        self.width, self.height = width, height
        self._option = mujoco.MjvOption()
        if show_collision:
            from haoi_envs.mjcf import COLLISION_GEOM_GROUP

            self._option.geomgroup[COLLISION_GEOM_GROUP] = 1
            self._option.skingroup[:] = 0

    def render(
        self,
        data: mujoco.MjData,
        camera: mujoco.MjvCamera | int | str = -1,
        decorate: Callable[[mujoco.MjvScene], None] | None = None,
    ) -> np.ndarray:
        """Renders the current state.

        Args:
            data: the simulation state (kinematics must be current).
            camera: a free camera, or a model camera id or name (-1: the default free camera).
            decorate: called with the scene before drawing, to add marker geoms.

        Returns:
            (H, W, 3) uint8 image.
        """
        self._renderer.update_scene(data, camera=camera, scene_option=self._option)
        scene = self._renderer.scene
        scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        if decorate is not None:
            decorate(scene)
        return self._renderer.render().copy()

    def close(self) -> None:
        """Frees the GL context."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def render_object(obj, q=None, size: int = 480, zoom: float = 1.5) -> np.ndarray:
    """Renders an articulated object alone at a joint state.

    Args:
        obj: the articulated object (``haoi_envs.objects.ArticulatedObject``).
        q: (J,) joint values, rad or m (``None``: closed).
        size: image width and height, pixels.
        zoom: camera distance as a multiple of the object's diagonal.

    Returns:
        (size, size, 3) uint8 image.
    """
    from haoi_envs.model_names import joint_qpos_adr
    from haoi_envs.scene import compose_model

    q = np.zeros(obj.num_joints) if q is None else np.asarray(q, dtype=np.float64)
    model = compose_model([obj.to_element(OBJECT_PREFIX)])
    data = mujoco.MjData(model)
    data.qpos[joint_qpos_adr(model, [OBJECT_PREFIX + j.name for j in obj.joints])] = q
    mujoco.mj_forward(model, data)
    r = SceneRenderer(model, size, size)
    try:
        return r.render(data, look_at_camera(obj.bounds(q), zoom=zoom))
    finally:
        r.close()


def save_image(path: str | os.PathLike, image: np.ndarray) -> None:
    """Writes a PNG atomically (temporary file, then rename)."""
    import imageio.v3 as iio

    from haoi_envs.atomic import atomic_write
    from haoi_envs.cli.outputs import make_dirs

    path = os.fspath(path)
    make_dirs(os.path.dirname(os.path.abspath(path)), "folder of the image")
    atomic_write(path, lambda tmp: iio.imwrite(tmp, image, extension=".png"), suffix=".png")
