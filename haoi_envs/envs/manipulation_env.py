"""The hand-agnostic articulated-object manipulation environment."""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from haoi_envs.envs.action_map import ActionMap
from haoi_envs.envs.embodiment import Embodiment
from haoi_envs.envs.env_checks import RENDER_MODES as RENDER_MODES
from haoi_envs.envs.env_checks import check_action, check_reset_hand_qpos, check_settings
from haoi_envs.envs.env_object import EnvObject, check_graspable, start_regions
from haoi_envs.envs.env_observation import OBS_MODES as OBS_MODES
from haoi_envs.envs.env_observation import ObjectPoints, observation_space
from haoi_envs.envs.env_view import EnvView
from haoi_envs.envs.episode_info import reset_info, step_info
from haoi_envs.envs.hand_tracking import HandTrackingMixin
from haoi_envs.envs.manipulation_scene import ManipulationScene
from haoi_envs.envs.manipulation_task import ManipulationTask, RewardWeights
from haoi_envs.envs.physics_stepper import WARNINGS_DIVERGED as WARNINGS_DIVERGED
from haoi_envs.envs.physics_stepper import PhysicsStepper
from haoi_envs.envs.scene_reader import SceneReader

if TYPE_CHECKING:
    from haoi_envs.objects import ArticulatedObject

RESET_HAND_QPOS = "hand_qpos"
"""``reset(options={"hand_qpos": q})`` starts the hand at joint positions q (nh,) instead of a
few centimetres out from a grasp region (a planner's first frame, a demonstration's start)."""


class ManipulationEnv(gym.Env, EzPickle, HandTrackingMixin):
    """Open or close an articulated object with a hand (base class; see the hand's subclass).

    The object's canonical frame is the world frame (its base is fixed at the origin, on the
    floor, z up). ``nh`` is the number of hand joints (6 wrist + fingers), ``J`` the number of
    object joints, ``nf`` the number of finger actuators.

    ## Action space
    ``Box(-1, 1, (6 + nf,), float32)``:

    | index | meaning | mapping |
    |---|---|---|
    | 0-2 | wrist translation delta x, y, z | ``a * 0.01`` m per step, added to the wrist target |
    | 3-5 | wrist rotation delta (Euler x, y, z) | ``a * 0.05`` rad per step, added to the target |
    | 6.. | finger actuator targets | ``a = -1..1`` maps linearly onto each actuator's range |

    ## Observation space
    ``obs_mode="state"``: ``Box(-inf, inf, (D,), float64)`` with, in order (the entries of
    :func:`~haoi_envs.envs.manipulation_task.observation_layout`, which also gives their slices):

    | slice | size | meaning | unit |
    |---|---|---|---|
    | hand qpos | nh | wrist slides, wrist hinges, finger joints | m, rad |
    | hand qvel | nh | their velocities | m/s, rad/s |
    | wrist position | 3 | hand root position | m |
    | wrist quaternion | 4 | hand root orientation, w x y z | - |
    | keypoints | 63 | the 21 MANO-21 keypoints, flattened (21, 3) | m |
    | object q | J | object joint values | rad or m |
    | object qdot | J | object joint velocities | rad/s or m/s |
    | goal | J | goal joint values | rad or m |
    | goal - q | J | remaining joint motion | rad or m |
    | region position | 3 | target grasp region centre in the palm frame | m |
    | region quaternion | 4 | target grasp region orientation in the palm frame | - |

    ``obs_mode="state+points"``: ``Dict(state=<the above>, points=Box((N, 3)), point_labels=
    Box((N, 2)))``, the object's surface points at the current joint state (m, object frame) and
    per point ``[on the moved part, graspable]`` in {0, 1}.

    ## Rewards
    ``reward = 0.5 reach + 0.5 contact + 2 joint + 5 success + ctrl`` with the default
    ``reward_weights`` (:class:`~haoi_envs.envs.manipulation_task.RewardWeights`; the task computes
    it, :meth:`~haoi_envs.envs.manipulation_task.ManipulationTask.get_reward`), with the parts in
    ``info``: ``reward_reach = 1 - tanh(10 d)`` (d: palm-and-fingertip centroid to the grasp
    region, m), ``reward_contact`` = min(contacts with the moved part, 3) / 3, ``reward_joint`` =
    progress of the moved joint from start to goal in [-1, 1], ``reward_success`` in {0, 1},
    ``reward_ctrl = -0.01 |a|^2`` (already weighted; a is the action clipped to [-1, 1]).

    ## Info
    ``success``, ``instruction`` (a sentence that states the task), ``joint_error`` (rad or m),
    ``num_contacts``, ``diverged`` (a MuJoCo warning or non-finite state ended the episode, which is
    then truncated and the last finite observation returned), and the reward parts.

    ## Tracking a hand configuration
    :meth:`actuator_targets`, :meth:`tracking_action`, :attr:`wrist_target`, :attr:`wrist_step`
    and :meth:`wrist_lag` (:class:`~haoi_envs.envs.hand_tracking.HandTrackingMixin`).

    Args:
        category: object category (``haoi_envs.constants.CATEGORIES``); ``None`` with ``object``.
        instance: instance index, or ``None`` for a new random instance at each reset.
        variant: object variant (cabinet: door/drawer; dishwasher: door/rack).
        task: ``"open"`` or ``"close"``.
        target: goal value of the moved joint, rad or m (``None``: the task's default).
        joint: index of the joint to move (eyeglasses have two).
        obs_mode: ``"state"`` or ``"state+points"``.
        num_points: points in the point cloud observation.
        frame_skip: physics steps (2 ms each) per environment step; the default, 20, gives
            25 Hz control, as Gymnasium-Robotics' hand environments.
        render_mode: ``"rgb_array"``, ``"human"`` (needs a display) or ``None``.
        width: rendered image width, pixels.
        height: rendered image height, pixels.
        terminate_on_success: end the episode when the task succeeds.
        object: an imported object instead of a category's (the ``Articulated-<Hand>-v0`` ids):
            a path to a URDF or MJCF file (:func:`haoi_envs.objects.load_object`), or an
            :class:`~haoi_envs.objects.ArticulatedObject`. ``category``, ``instance`` and
            ``variant`` then do not apply (pass ``category=None``).
        graspable: with a file ``object``, the links or bodies whose boxes become grasp regions
            (or ``{name: label}``); ``None``: one region per moving part.
        reward_weights: the reward's weights and shapes, a
            :class:`~haoi_envs.envs.manipulation_task.RewardWeights` or a dict of some of its
            fields (e.g. ``{"success": 10.0}``); ``None``: the defaults above.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 25}  # noqa: RUF012
    action_space: spaces.Box

    def __init__(
        self,
        embodiment: Embodiment,
        category: str | None = "laptop",
        instance: int | None = 0,
        variant: str | None = None,
        task: str = "open",
        target: float | None = None,
        joint: int = 0,
        obs_mode: str = "state",
        num_points: int = 512,
        frame_skip: int = 20,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        terminate_on_success: bool = False,
        object: str | os.PathLike | ArticulatedObject | None = None,
        graspable: list[str] | Mapping[str, str] | None = None,
        reward_weights: RewardWeights | Mapping[str, float] | None = None,
    ):
        EzPickle.__init__(
            self, category=category, instance=instance, variant=variant, task=task,
            target=target, joint=joint, obs_mode=obs_mode, num_points=num_points,
            frame_skip=frame_skip, render_mode=render_mode, width=width, height=height,
            terminate_on_success=terminate_on_success, object=object, graspable=graspable,
            reward_weights=reward_weights,
        )  # fmt: skip
        self._object = EnvObject.of(category, instance, variant, object, graspable)
        category, instance, variant = (
            self._object.category,
            self._object.instance,
            self._object.variant,
        )
        check_settings(task, obs_mode, render_mode, frame_skip, num_points)
        self.reward_weights = RewardWeights.coerce(reward_weights)
        self.embodiment = embodiment
        self.category, self.instance, self.variant = category, instance, variant
        self.task_kind, self.target, self.joint = task, target, joint
        self.obs_mode, self.num_points, self.frame_skip = obs_mode, int(num_points), int(frame_skip)
        self.render_mode, self.width, self.height = render_mode, width, height
        self.terminate_on_success = terminate_on_success
        self._view: EnvView | None = None
        self._load(self._object.make(None))
        nu = len(self.scene.actuator_ids)
        self.action_space = spaces.Box(-1.0, 1.0, (nu,), np.float32)
        self._action_shape = self.action_space.shape
        self.observation_space = observation_space(obs_mode, self._reader.size, self.num_points)

    # ------------------------------------------------------------------ construction
    def _load(self, obj) -> None:
        old = getattr(self, "scene", None)
        if old is not None and old.obj is obj:
            return
        check_graspable(obj)
        self.obj = obj
        self.scene = ManipulationScene(obj, self.embodiment)
        self.model = self.scene.model
        self.task = ManipulationTask.make(
            obj, self.task_kind, self.target, self.joint, self.reward_weights
        )
        self._regions, self._moved_part = start_regions(obj, self.joint)
        self._region = self._regions[0]
        self._reader = SceneReader(self.scene, self.task, self._moved_part)
        self._reader.set_region(self._region)
        self._stepper = PhysicsStepper(self.model)
        self._ctrl = np.zeros(self.model.nu)
        self.actions = ActionMap(self.scene.ctrl_range)
        ids = self.scene.actuator_ids
        self._act_wrist, self._act_finger = ids[:6], ids[6:]
        self._act_all = len(ids) == self.model.nu and bool((ids == np.arange(len(ids))).all())
        self._scratch: mujoco.MjData | None = None  # actuator_targets' data, of this model
        self.data = mujoco.MjData(self.model)
        self._points: ObjectPoints | None = None
        if self.obs_mode == "state+points":
            self._points = ObjectPoints(
                obj, self.num_points, self._moved_part, self.scene.part_body_ids
            )
        if self._view is not None:
            self._view.close()
            self._view = None

    @property
    def data(self) -> mujoco.MjData:
        """The simulation state (``MjData``); assigning another one of the same model (as the
        dm_env view does with its ``Physics``' data) makes the environment read and step it."""
        return self._data

    @data.setter
    def data(self, data: mujoco.MjData) -> None:
        self._data = data
        self._qpos, self._qvel = data.qpos, data.qvel
        self._targets = data.ctrl if self._act_all else np.zeros(len(self.scene.actuator_ids))
        self._targets_wrist = self._targets[:6]
        self._stepper.bind(data)
        self._reader.bind(data)

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if self.instance is None and self._object.imported is None:
            self._load(self._object.make(self.np_random))
        m, d, s = self.model, self.data, self.scene
        mujoco.mj_resetData(m, d)
        s.set_object_q(d, self.task.start)
        self._region = int(self._regions[self.np_random.integers(len(self._regions))])
        self._reader.set_region(self._region)
        d.qpos[s.wrist_qpos_adr] = self.actions.clip_wrist(
            s.approach_wrist(d, self._region, self.np_random)
        )
        hand = (options or {}).get(RESET_HAND_QPOS)
        if hand is not None:
            d.qpos[s.hand_qpos_adr] = check_reset_hand_qpos(hand, s.num_hand_joints)
        mujoco.mj_forward(m, d)
        self._hold_hand()
        self._stepper.mark()
        return self.observation(), reset_info(self.task)

    def step(self, action):
        a = self.apply_action(action)
        diverged = self._stepper.step(self.frame_skip)  # restored to before it if it diverged
        obs = self.observation()
        reward, success, info = self.evaluate(a, diverged)
        terminated = success and self.terminate_on_success
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, diverged, info

    def apply_action(self, action) -> np.ndarray:
        """Validates an action and writes the actuator targets it maps to into ``data.ctrl``.

        The mapping is the action table's (class docstring); ``step`` calls this, and so does a
        driver that steps the physics itself (the dm_env view).

        Args:
            action: (6 + nf,) numbers, clipped to [-1, 1].

        Returns:
            (6 + nf,) float64 the action, clipped to [-1, 1] (a new array).

        Raises:
            InvalidArgumentError: wrong shape, or NaN/infinite entries (never fed to physics).
        """
        a = check_action(action, self._action_shape)
        t = self._targets  # data.ctrl itself when the actuators are all and in order
        self.actions.write(a, t, self._targets_wrist)
        if not self._act_all:
            self._ctrl[self.scene.actuator_ids] = t
            self._data.ctrl[...] = self._ctrl
        return a

    def evaluate(
        self, action: np.ndarray, diverged: bool = False
    ) -> tuple[float, bool, dict[str, Any]]:
        """The reward, success and info of the current state after an action.

        The task computes them (:meth:`ManipulationTask.get_reward`) from what this reads of the
        simulation; ``step`` calls this after the physics, and so does the dm_env view.

        Args:
            action: (6 + nf,) the clipped action :meth:`apply_action` returned.
            diverged: whether the step diverged (reported in ``info``).

        Returns:
            ``(reward, success, info)``, ``info`` as in the class docstring.
        """
        meas = self._reader.measure()
        ev = self.task.get_reward(meas, action)
        return ev.reward, ev.success, step_info(self.task, meas, ev, diverged)

    def observation(self) -> np.ndarray | dict[str, np.ndarray]:
        """The observation of the current state (the class docstring's), new arrays.

        ``step`` and ``reset`` return it; the dm_env view reads it after its own steps.
        """
        o, pts = self._reader.observe(), self._points
        if pts is None:
            return o
        return {"state": o, "points": self.point_cloud(), "point_labels": pts.labels.copy()}

    def point_cloud(self) -> np.ndarray:
        """(N, 3) float32 object surface points at the current joint state, object frame, m.

        Raises:
            AttributeError: the environment was made with ``obs_mode="state"`` (no points).
        """
        if self._points is None:
            raise AttributeError("point_cloud() needs obs_mode='state+points'")
        return self._points.points(self.data)

    # ------------------------------------------------------------------ rendering
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._view is None:
            self._view = EnvView(self.model, self.width, self.height)
        if self.render_mode == "human":
            self._view.show(self.data)
            return None
        bounds = self.obj.bounds(self.data.qpos[self.scene.obj_qpos_adr])
        return self._view.frame(self.data, bounds, self.data.site_xpos[self.scene.kp_site_ids])

    def close(self):
        if self._view is not None:
            self._view.close()
            self._view = None
