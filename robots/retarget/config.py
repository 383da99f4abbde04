"""Settings of the ShadowHand retargeter."""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
from dataclasses import dataclass
from typing import Any

from haoi_envs.config import JsonConfig, check_float, check_int
from haoi_envs.errors import InvalidArgumentError, check_choice

INPUT_FRAMES: tuple[str, ...] = ("world", "camera", "wrist")
"""Frames the input keypoints may be given in (see :mod:`robots.retarget.frames`)."""

SCALE_METHODS: tuple[str, ...] = ("bones", "fit")
"""How the human-to-robot scale is calibrated when it is not given (see
:mod:`robots.retarget.scale`)."""

KEYPOINT_TASKS: tuple[str, ...] = ("stacked", "frame_tasks")
"""Formulations of the keypoint objective: one stacked task, or one mink FrameTask per keypoint."""

MODES: tuple[str, ...] = ("keypoints", "object")
"""Retargeting modes: ``"keypoints"`` (plain: the 21 keypoints, the object only as a collision
limit at its rest pose) and ``"object"`` (object-aware, :mod:`robots.retarget.object_terms`)."""

SOLVERS: tuple[str, ...] = ("daqp", "quadprog", "osqp", "proxqp", "clarabel")
"""QP solvers accepted (through qpsolvers); daqp is the default and the only one benchmarked."""


_NON_NEGATIVE_FLOATS: tuple[str, ...] = (
    "weight_wrist", "weight_knuckles", "weight_middle", "weight_distal", "weight_tips",
    "orientation_weight", "posture_weight", "smoothing_weight", "smoothing_weight_translation",
    "prediction", "robust_delta", "lm_damping", "damping", "step_tol", "collision_min_distance",
    "collision_detection_distance", "object_detection_distance", "contact_weight",
    "penetration_weight", "contact_distance", "contact_gap", "contact_press",
    "object_init_lm_damping", "object_init_step_tol", "object_step_tol",
)  # fmt: skip
"""Fields that must be finite numbers >= 0."""

_POSITIVE_INTS: tuple[str, ...] = ("max_iters", "init_iters", "fit_frames", "contact_press_ramp")
"""Fields that must be integers >= 1."""


def _real(v: Any) -> bool:
    """A finite real number (numpy scalars included), not a boolean."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class RetargetConfig(JsonConfig):
    """Settings of :class:`robots.retarget.Retargeter`. All lengths in metres, angles in radians.

    JSON round trip (``to_dict``/``from_dict``/``from_json``/``load``/``save``) is the shared
    :class:`haoi_envs.config.JsonConfig`'s: unknown keys are refused with the nearest valid one
    suggested, ``placement`` comes back as a tuple; errors are
    :class:`~haoi_envs.errors.InvalidArgumentError`.

    Attributes:
        mode: ``"keypoints"`` (plain keypoint retargeting, the default) or ``"object"``
            (object-aware; see :data:`MODES`).
        input_frame: frame of the input keypoints: ``"world"`` (z up), ``"camera"`` (x right,
            y down, z forward) or ``"wrist"`` (the MANO-like hand frame).
        placement: world position (m) given to the mean wrist of a ``"camera"`` sequence, and to
            the wrist of a ``"wrist"`` sequence.
        scale: human-to-robot scale; ``None`` calibrates it per sequence (``scale_method``).
        scale_method: ``"bones"`` (least-squares ratio of the 20 bone lengths to the Shadow's at
            rest) or ``"fit"`` (the scale that minimises the mean keypoint error on a subsample
            of frames, searched around the ``"bones"`` value).
        weight_wrist: keypoint-task cost of the wrist keypoint (1/m).
        weight_knuckles: cost of the thumb CMC and the four MCPs.
        weight_middle: cost of the thumb MCP and the four PIPs.
        weight_distal: cost of the thumb IP and the four DIPs.
        weight_tips: cost of the five fingertips.
        keypoint_task: ``"stacked"`` (one :class:`~robots.retarget.keypoint_task.KeypointTask`
            for the 21 sites) or ``"frame_tasks"`` (21 position-only ``mink.FrameTask``: the
            same optimum, slower; ``robust_delta`` does not apply).
        orientation_weight: cost (1/rad) of matching the palm orientation to the wrist frame built
            from keypoints 0, 5, 9 and 13.
        posture_weight: cost (1/rad) pulling the 24 Shadow joints toward the neutral posture.
        smoothing_weight: cost (1/rad) pulling the Shadow joints and wrist hinges toward the
            previous frame's solution (temporal smoothing).
        smoothing_weight_translation: the same for the wrist slides (1/m).
        robust_delta: Huber threshold of the keypoint task (m): a keypoint farther than this from
            its target (an outlier or an unreachable target) pulls no harder than one at this
            distance; 0 gives plain least squares.
        lm_damping: Levenberg-Marquardt damping of the keypoint task (unitless; scales with the
            squared weighted error, bounding steps toward unreachable targets).
        damping: global damping (all dofs) of the QP Hessian.
        prediction: warm start by constant-velocity extrapolation of the last two solutions,
            ``q0 = q[t-1] + prediction (q[t-1] - q[t-2])`` (0 = start from the last solution).
        max_iters: most solver iterations per frame (warm-started from the previous frame).
        init_iters: most iterations on the first valid frame (cold start from a wrist alignment).
        step_tol: adaptive stop: a frame's iterations end once a step moved no keypoint site by
            more than this (m, per coordinate).
        limit_gain: gain of the joint and tendon limits (0, 1].
        solver: QP solver (``"daqp"``).
        collision_avoidance: keep hand collision geoms off the other collision geoms of the model
            (objects, floor) when the retargeter is given a scene model.
        collision_min_distance: clearance kept by collision avoidance (m).
        collision_detection_distance: distance below which a pair is constrained (m).
        fit_frames: frames subsampled by ``scale_method="fit"``.
        object_detection_distance: ``"object"`` mode: ``collision_detection_distance`` of its
            collision limit (m; the hand works close to the part, where the plain mode's 2 cm
            puts most of the hand's geoms in the QP at every step).
        contact_weight: ``"object"`` mode: cost (1/m) of a contact target (a ShadowHand finger
            capsule point where the human's finger touched the moved part).
        penetration_weight: ``"object"`` mode: cost (1/m) pushing a hand collision geom out of
            the object (or the floor) when closer than ``collision_min_distance``
            (:class:`~robots.retarget.object_terms.PenetrationTask`).
        contact_distance: ``"object"`` mode: a human finger segment whose capsule surface is
            within this of the moved part touches it (m).
        contact_gap: ``"object"`` mode: distance (m) from the robot capsule's surface to the
            part's at a contact target (at least ``collision_min_distance``, which the
            collision limit keeps).
        contact_press: ``"object"`` mode: depth (m) the contacting fingers are pressed into the
            part in the output joint positions (their servos then grip; the thumb included).
        contact_press_ramp: ``"object"`` mode: frames over which the press grows from 0 (the
            first frame, where the env starts the hand, is not pressed).
        carry_to_start: ``"object"`` mode: when the replay starts the object elsewhere than
            the source's first frame, carry the hand targets with the moved part to it.
        hole_hook: ``"object"`` mode: where the moved part has a hole wider than a fingertip
            at the grasp (a scissors ring), the index fingertip's contact target goes inside
            it, against the wall on the side the part moves toward
            (:mod:`robots.retarget.hole_hook`; the demos builder's last refinement).
        object_init_lm_damping: ``"object"`` mode: keypoint-task damping of the first frame's
            collision-free convergence
            (:meth:`robots.retarget.solve_loop.SolveLoop.cold_start_object`).
        object_init_step_tol: ``"object"`` mode: its adaptive-stop threshold (m).
        object_step_tol: ``"object"`` mode: ``step_tol`` of the warm-started frames (m; its
            steps cost more, and the contact targets hold the fingers where they matter).
    """

    mode: str = "keypoints"
    input_frame: str = "world"
    placement: tuple[float, float, float] = (0.0, 0.0, 0.3)
    scale: float | None = None
    scale_method: str = "bones"
    weight_wrist: float = 1.0
    weight_knuckles: float = 1.0
    weight_middle: float = 1.0
    weight_distal: float = 1.0
    weight_tips: float = 1.0
    keypoint_task: str = "stacked"
    orientation_weight: float = 0.02
    posture_weight: float = 1e-3
    smoothing_weight: float = 2e-3
    smoothing_weight_translation: float = 0.05
    robust_delta: float = 0.03
    lm_damping: float = 1.0
    damping: float = 1e-4
    prediction: float = 0.0
    max_iters: int = 4
    init_iters: int = 60
    step_tol: float = 2e-3
    limit_gain: float = 0.95
    solver: str = "daqp"
    collision_avoidance: bool = True
    collision_min_distance: float = 0.002
    collision_detection_distance: float = 0.02
    fit_frames: int = 24
    object_detection_distance: float = 0.005
    contact_weight: float = 3.0
    penetration_weight: float = 10.0
    contact_distance: float = 0.008
    contact_gap: float = 0.003
    contact_press: float = 0.005
    contact_press_ramp: int = 10
    carry_to_start: bool = True
    hole_hook: bool = False
    object_init_lm_damping: float = 0.1
    object_init_step_tol: float = 5e-4
    object_step_tol: float = 0.004

    def __post_init__(self) -> None:
        check_choice("retargeting mode", self.mode, MODES)
        check_choice("input frame", self.input_frame, INPUT_FRAMES)
        check_choice("scale method", self.scale_method, SCALE_METHODS)
        check_choice("QP solver", self.solver, SOLVERS)
        check_choice("keypoint task", self.keypoint_task, KEYPOINT_TASKS)
        try:
            placement = tuple(self.placement)
        except TypeError:  # not a sequence
            placement = ()
        if len(placement) != 3 or not all(_real(v) for v in placement):
            raise InvalidArgumentError(
                f"placement must be 3 finite numbers (x, y, z in metres), got {self.placement!r}"
            )
        object.__setattr__(self, "placement", tuple(float(v) for v in placement))
        if self.scale is not None:
            check_float("scale (None: calibrate per sequence)", self.scale, 0.0, open_lo=True)
        for name in _NON_NEGATIVE_FLOATS:
            check_float(name, getattr(self, name), 0.0)
        for name in _POSITIVE_INTS:
            check_int(name, getattr(self, name), 1)
        check_float("limit_gain", self.limit_gain, 0.0, 1.0, open_lo=True)

    @property
    def group_weights(self) -> dict[str, float]:
        """Keypoint-task cost per keypoint group (keys of ``KEYPOINT_GROUPS``)."""
        return {
            "wrist": self.weight_wrist,
            "knuckles": self.weight_knuckles,
            "middle_joints": self.weight_middle,
            "distal_joints": self.weight_distal,
            "tips": self.weight_tips,
        }

    def replace(self, **changes: Any) -> RetargetConfig:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def config_error(cls, what: str, message: str) -> Exception:
        """Errors of the JSON round trip name the class (an unknown key reads
        ``unknown RetargetConfig field(s): unknown keys [...]; valid: [...]. Did you mean ...``)."""
        if what == "config":
            unknown = message.startswith("unknown keys")
            what = "unknown RetargetConfig field(s):" if unknown else "RetargetConfig"
        return InvalidArgumentError(f"{what} {message}")

    def to_json(self) -> str:
        """The settings as compact JSON text (sorted keys, no indentation: the text stored in
        every result's ``config_json`` stays the same as before the shared base)."""
        return json.dumps(self.to_dict(), sort_keys=True)
