"""The hand-agnostic articulated-object manipulation environment."""

from __future__ import annotations

import math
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
from haoi_envs.envs.env_object import EnvObject
from haoi_envs.envs.env_view import EnvView
from haoi_envs.envs.manipulation_scene import ManipulationScene
from haoi_envs.envs.manipulation_task import ManipulationTask, RewardWeights
from haoi_envs.envs.scene_reader import SceneReader
from haoi_envs.errors import InvalidArgumentError, check_choice

if TYPE_CHECKING:
    from haoi_envs.objects import ArticulatedObject

OBS_MODES = ("state", "state+points")
RENDER_MODES = ("rgb_array", "human")
WARNINGS_DIVERGED = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
)
_W0, _W1, _W2 = (int(w) for w in WARNINGS_DIVERGED)
RESET_HAND_QPOS = "hand_qpos"
"""``reset(options={"hand_qpos": q})`` starts the hand at joint positions q (nh,) instead of a
few centimetres out from a grasp region (a planner's first frame, a demonstration's start)."""


class ManipulationEnv(gym.Env, EzPickle):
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
        check_choice("task", task, ("open", "close"))
        check_choice("obs_mode", obs_mode, OBS_MODES)
        if render_mode is not None:
            check_choice("render_mode", render_mode, RENDER_MODES)
        if not isinstance(frame_skip, int | np.integer) or frame_skip < 1:
            raise InvalidArgumentError(f"frame_skip must be a positive integer, got {frame_skip!r}")
        if obs_mode == "state+points" and num_points < 1:
            raise InvalidArgumentError(f"num_points must be positive, got {num_points}")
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
        state = spaces.Box(-np.inf, np.inf, (self._reader.size,), np.float64)
        if obs_mode == "state":
            self.observation_space = state
        else:
            self.observation_space = spaces.Dict(
                {
                    "state": state,
                    "points": spaces.Box(-np.inf, np.inf, (self.num_points, 3), np.float32),
                    "point_labels": spaces.Box(0.0, 1.0, (self.num_points, 2), np.float32),
                }
            )

    # ------------------------------------------------------------------ construction
    def _load(self, obj) -> None:
        old = getattr(self, "scene", None)
        if old is not None and old.obj is obj:
            return
        if not obj.grasp_regions:
            raise InvalidArgumentError(
                f"object {obj.name!r} has no grasp region, so the hand has nowhere to start; "
                "import it with graspable= names or None (one region per moving part)"
            )
        self.obj = obj
        self.scene = ManipulationScene(obj, self.embodiment)
        self.model = self.scene.model
        self.task = ManipulationTask.make(
            obj, self.task_kind, self.target, self.joint, self.reward_weights
        )
        moved = obj.joints[self.joint].part
        regions = [k for k, r in enumerate(obj.grasp_regions) if r.part == moved]
        self._regions = regions or list(range(len(obj.grasp_regions)))
        self._region = self._regions[0]
        self._moved_part = [p.name for p in obj.parts].index(moved)
        self._reader = SceneReader(self.scene, self.task, self._moved_part)
        self._reader.set_region(self._region)
        self._good_qpos = np.zeros(self.model.nq)
        self._good_qvel = np.zeros(self.model.nv)
        self._ctrl = np.zeros(self.model.nu)
        self.actions = ActionMap(self.scene.ctrl_range)
        ids = self.scene.actuator_ids
        self._act_wrist, self._act_finger = ids[:6], ids[6:]
        self._act_all = len(ids) == self.model.nu and bool((ids == np.arange(len(ids))).all())
        self._warn0 = 0
        self._scratch: mujoco.MjData | None = None  # actuator_targets' data, of this model
        self.data = mujoco.MjData(self.model)
        if self.obs_mode == "state+points":
            self._init_points()
        if self._view is not None:
            self._view.close()
            self._view = None

    def _init_points(self) -> None:
        pc = self.obj.sample_point_cloud(self.num_points, q=None, seed=0)
        poses0 = self.obj.part_poses(np.zeros(self.obj.num_joints))  # (P, 4, 4)
        pid = pc.part_id
        inv = np.linalg.inv(poses0)[pid]  # (N, 4, 4)
        self._pc_local = np.einsum("nij,nj->ni", inv[:, :3, :3], pc.points) + inv[:, :3, 3]
        self._pc_part = pid
        self._pc_labels = np.stack(
            [(pid == self._moved_part).astype(np.float32), pc.graspable.astype(np.float32)], 1
        )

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
        self._warning_number = data.warning.number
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
            d.qpos[s.hand_qpos_adr] = self._check_hand_qpos(hand)
        mujoco.mj_forward(m, d)
        self.actions.wrist_target[:] = self.actions.clip_wrist(d.qpos[s.wrist_qpos_adr])
        self._ctrl[:] = 0.0
        self._ctrl[self._act_wrist] = self.actions.wrist_target
        # Finger targets start where the fingers are (actuator length = joint or tendon value).
        lengths = d.actuator_length[self._act_finger] / m.actuator_gear[self._act_finger, 0]
        self._ctrl[self._act_finger] = np.clip(lengths, *s.ctrl_range[6:].T)
        d.ctrl[:] = self._ctrl
        self._warn0 = self._diverged_warnings()
        info = {"success": False, "instruction": self.task.instruction, "joint_error": 0.0,
                "num_contacts": 0, "diverged": False}  # fmt: skip
        return self.observation(), info

    def _check_hand_qpos(self, hand_qpos) -> np.ndarray:
        nh = self.scene.num_hand_joints
        try:
            q = np.asarray(hand_qpos, dtype=np.float64)
        except (TypeError, ValueError):
            q = np.zeros(0)
        if q.shape != (nh,) or not np.isfinite(q).all():
            raise InvalidArgumentError(
                f"hand_qpos must be ({nh},) finite joint positions (m, rad), got "
                f"{np.shape(hand_qpos)}"
            )
        return q

    def step(self, action):
        a = self.apply_action(action)
        m, d = self.model, self._data
        qpos, qvel = self._qpos, self._qvel
        self._good_qpos[...] = qpos
        self._good_qvel[...] = qvel
        # mj_step2, (frame_skip - 1) mj_step, mj_step1: the same physics as frame_skip mj_step
        # calls, with positions, contacts and sites in sync with qpos for the observation.
        mujoco.mj_step2(m, d)
        if self.frame_skip > 1:
            mujoco.mj_step(m, d, nstep=self.frame_skip - 1)
        mujoco.mj_step1(m, d)
        diverged = self._diverged_warnings() != self._warn0 or not math.isfinite(
            np.add.reduce(qpos)
        )
        if diverged:
            qpos[:], qvel[:] = self._good_qpos, self._good_qvel
            d.qacc_warmstart[:] = 0.0
            mujoco.mj_forward(m, d)
            self._warn0 = self._diverged_warnings()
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
        try:
            a = np.array(action, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise InvalidArgumentError(
                f"action must be {self.action_space.shape} numbers in [-1, 1], got "
                f"{type(action).__name__} ({e})"
            ) from None
        if a.shape != self._action_shape:
            raise InvalidArgumentError(
                f"action has shape {a.shape}, expected {self.action_space.shape}"
            )
        if not math.isfinite(np.add.reduce(a)):  # a.sum(), without its Python wrapper
            bad = np.flatnonzero(~np.isfinite(a)).tolist()
            raise InvalidArgumentError(
                f"action contains NaN or infinite values at indices {bad}; they are never fed "
                "to the physics"
            )
        t = self._targets  # data.ctrl itself when the actuators are all and in order
        self.actions.write(a, t, self._targets_wrist)
        if not self._act_all:
            self._ctrl[self.scene.actuator_ids] = t
            self._data.ctrl[...] = self._ctrl
        return a

    def actuator_targets(self, hand_qpos: np.ndarray) -> np.ndarray:
        """Actuator targets (nu,) that hold the hand at joint positions ``hand_qpos`` (nh,).

        Each position actuator's target is its transmission's length at that configuration (a
        joint's value, or a tendon's length), so a tracking controller can follow any planned
        hand configuration (a planned, generated or retargeted frame).

        Raises:
            InvalidArgumentError: ``hand_qpos`` is not (nh,) finite values.
        """
        q = np.asarray(hand_qpos, dtype=np.float64)
        nh = self.scene.num_hand_joints
        if q.shape != (nh,) or not np.isfinite(q).all():
            raise InvalidArgumentError(f"hand_qpos must be ({nh},) finite values, got {q.shape}")
        m = self.model
        scratch = self._scratch
        if scratch is None:
            scratch = self._scratch = mujoco.MjData(m)
        scratch.qpos[:] = self.data.qpos
        scratch.qpos[self.scene.hand_qpos_adr] = q
        mujoco.mj_fwdPosition(m, scratch)
        ids = self.scene.actuator_ids
        lo, hi = self.scene.ctrl_range.T
        return np.clip(scratch.actuator_length[ids] / m.actuator_gear[ids, 0], lo, hi)

    @property
    def wrist_target(self) -> np.ndarray:
        """(6,) the wrist actuators' current targets (slides m, Euler hinges rad); a copy."""
        return self.actions.wrist_target.copy()

    @property
    def wrist_step(self) -> np.ndarray:
        """(6,) the most the wrist targets move in one step at full action (m, rad)."""
        return self.actions.wrist_step.copy()

    def wrist_lag(self, targets: np.ndarray) -> float:
        """How many steps' travel (at full action) the wrist target is from ``targets[:6]``
        (:meth:`ActionMap.wrist_lag`)."""
        return self.actions.wrist_lag(targets)

    def tracking_action(self, targets: np.ndarray) -> np.ndarray:
        """The action (in [-1, 1]) that moves the actuator targets toward ``targets`` (nu,).

        The wrist moves toward its target by at most one step's limit (0.01 m, 0.05 rad); the
        finger targets are set directly. The inverse of the action mapping in the class
        docstring: ``step(tracking_action(actuator_targets(q)))`` tracks a hand configuration.
        """
        t = np.asarray(targets, dtype=np.float64)
        if t.shape != (len(self.scene.actuator_ids),):
            raise InvalidArgumentError(
                f"targets must have shape ({len(self.scene.actuator_ids)},), got {t.shape}"
            )
        return self.actions.tracking_action(t)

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
        info = {
            "success": ev.success,
            "instruction": self.task.instruction,
            "joint_error": ev.joint_error,
            "num_contacts": meas.num_contacts,
            "diverged": diverged,
        }
        info.update(ev.parts)
        return ev.reward, ev.success, info

    def _diverged_warnings(self) -> int:
        """How many times the warnings of a diverging simulation were raised (in ``data``)."""
        w = self._warning_number
        return int(w[_W0]) + int(w[_W1]) + int(w[_W2])

    def observation(self) -> np.ndarray | dict[str, np.ndarray]:
        """The observation of the current state (the class docstring's), new arrays.

        ``step`` and ``reset`` return it; the dm_env view reads it after its own steps.
        """
        o = self._reader.observe()
        if self.obs_mode == "state":
            return o
        return {"state": o, "points": self.point_cloud(), "point_labels": self._pc_labels.copy()}

    def point_cloud(self) -> np.ndarray:
        """(N, 3) float32 object surface points at the current joint state, object frame, m."""
        d, s = self.data, self.scene
        bid = s.part_body_ids[self._pc_part]
        R = d.xmat[bid].reshape(-1, 3, 3)
        pts = np.einsum("nij,nj->ni", R, self._pc_local) + d.xpos[bid]
        return pts.astype(np.float32)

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
