"""Physics-validated manipulation sequences: grasp, then drive the part through contact only.

For one grasp plan (:mod:`haoi_envs.data.grasps`) and a start and goal joint state, the MANO-like
hand (position servos, on a mount whose first wrist hinge turns about the object's joint axis,
:mod:`haoi_envs.data.mounted_hand`) is placed at a pre-grasp pose off the surface, approaches,
closes its fingers onto the part, and then follows a reference that moves with the grasped part:
the wrist pose at the grasp carried along the joint's motion with a smoothstep profile, targets
interpolated every 2 ms substep. The object is never driven directly; it moves only through
contact. Settings follow ``shared/notes/contact-physics.md`` (they are the scene defaults).

Every sequence records ``frames`` frames over the manipulation and a short hold: the hand's MANO
parameters (from its joint values), the 21 keypoints, object q and J, the contact count and the
deepest penetration. A sequence is kept only if the joint ended within the task tolerance of the
goal, the hand touched the moved part throughout (no gap longer than ``max_contact_gap`` frames)
and the penetration stayed under 2 mm; otherwise the first failed check names the rejection.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np

from haoi_envs.data.build import unit_generator
from haoi_envs.data.captions import MotionFacts, describe
from haoi_envs.data.grasps import (
    HOOK_MIN_START,
    VARIANTS,
    GraspPlan,
    plan_grasp,
    sample_grasp_points,
    strategy_for,
)
from haoi_envs.data.mounted_hand import (
    MountedManoEmbodiment,
    canonical_hand_qpos,
    mount_rotation,
    wrist_local,
)
from haoi_envs.data.schema import (
    REJECT_DIVERGED,
    REJECT_GOAL_NOT_REACHED,
    REJECT_GRASP_FAILED,
    REJECT_LOST_CONTACT,
    REJECT_PENETRATION,
    RejectedAttempt,
    SequenceRecord,
    joint_vector,
)
from haoi_envs.data.synthesis_contacts import ContactReadout
from haoi_envs.data.synthesis_motion import CORRECT_EVERY as CORRECT_EVERY
from haoi_envs.data.synthesis_motion import CORRECT_GAIN as CORRECT_GAIN
from haoi_envs.data.synthesis_motion import Recording, manipulate, smoothstep
from haoi_envs.envs.manipulation_scene import ManipulationScene
from haoi_envs.envs.manipulation_task import SUCCESS_TOLERANCE
from haoi_envs.errors import InvalidArgumentError, check_choice

PENETRATION_LIMIT = 0.002
"""Deepest hand-object penetration (m) a kept sequence may show in any frame."""

TASK_FRACTIONS: tuple[tuple[str, float, float], ...] = (
    ("open", 0.0, 0.35),
    ("open", 0.0, 0.5),
    ("open", 0.0, 0.65),
    ("open", 0.0, 0.8),
    ("open", 0.15, 0.9),
    ("close", 0.5, 0.0),
    ("close", 0.7, 0.0),
    ("close", 0.9, 0.3),
    ("close", 0.75, 0.35),
    ("close", 0.6, 0.1),
)
"""(task, start, goal) as fractions of the joint range: the ten settings of an instance under
``SynthesisConfig(task_sampling="table")`` (each jittered per instance by :data:`TASK_JITTER`).
Ten goal values per category, so a model trained on them cannot be asked for another amount."""
TASK_SAMPLING: tuple[str, ...] = ("uniform", "table")
"""How an instance's (task, start, goal) settings are chosen: ``"uniform"`` draws them over the
range (:func:`sampled_task_settings`, the default); ``"table"`` jitters :data:`TASK_FRACTIONS`
(the generator's version 1)."""
MIN_TASK_SPAN = 0.2
"""Smallest motion of a drawn setting, fraction of the range."""
OPEN_FROM_CLOSED = 0.5
"""Share of drawn openings that start fully closed (the rest start 5-45% open)."""
CLOSE_FROM_OPEN = 0.25
"""Share of drawn closings that start fully open (the rest start 45-95% open)."""
CLOSE_FULLY = 0.4
"""Share of drawn closings that end fully closed (the rest stop 5% up the range or more)."""
MAX_OPEN_GOAL = 0.95
"""Highest goal of a drawn opening, fraction of the range."""
ROOM_STRATEGIES = {"hook": HOOK_MIN_START, "pinch": 0.25}
"""Strategies whose fingers go round or beside the part need room: their tasks keep the joint at
least this fraction of its range open (the start of an opening, the end of a closing)."""
TASK_JITTER = 0.03
"""Per-instance jitter of the task fractions (fraction of the range)."""

_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
)


@dataclass(frozen=True)
class SynthesisConfig:
    """Timing and acceptance settings of the synthesis.

    Attributes:
        frames: frames recorded per sequence (over the manipulation and the hold).
        standoff: pre-grasp distance from the grasp pose along the approach, m.
        approach_s: time to move from the pre-grasp to the grasp pose, s.
        close_s: time to close the fingers, s.
        settle_s: time to let the grasp settle, s.
        hold_s: time the hand holds the goal after the motion, s.
        speed: reference speed of the grasp point, m/s (the duration follows from the path).
        min_motion_s: shortest manipulation, s.
        max_motion_s: longest manipulation, s.
        penetration_limit: deepest allowed penetration in any frame, m.
        max_contact_gap: longest run of frames without contact with the moved part.
        max_correction: largest lead of the reference over the goal while holding, rad (and
            0.15 of it in metres for slides): the hand corrects the part's lag.
        hand_shape_std: standard deviation of the per-instance hand shape (0: mean hand).
        task_sampling: how an instance's start and goal values are chosen, one of
            :data:`TASK_SAMPLING`.
    """

    frames: int = 100
    standoff: float = 0.04
    approach_s: float = 0.15
    close_s: float = 0.2
    settle_s: float = 0.06
    hold_s: float = 0.3
    speed: float = 0.25
    min_motion_s: float = 0.8
    max_motion_s: float = 2.5
    penetration_limit: float = PENETRATION_LIMIT
    max_contact_gap: int = 3
    max_correction: float = 0.35
    hand_shape_std: float = 0.0
    task_sampling: str = "uniform"

    def __post_init__(self) -> None:
        check_choice("task_sampling", self.task_sampling, TASK_SAMPLING)


@dataclass(frozen=True)
class Attempt:
    """The outcome of one synthesised attempt.

    Attributes:
        ok: whether it passed every check.
        reason: rejection reason (``""`` when ok).
        detail: a short note on the failed check.
        hand_qpos: (T, 27) canonical hand joints.
        keypoints: (T, 21, 3) m.
        object_q: (T, J).
        contacts: (T,) hand-object contact count.
        moved_contacts: (T,) contacts with the moved part.
        penetration: (T,) m.
        grasp_contacts: contacts with the moved part when the grasp had settled.
        grasp_penetration: deepest penetration then, m.
        duration: manipulation time, s.
        frame_dt: time between frames, s.
    """

    ok: bool
    reason: str = ""
    detail: str = ""
    hand_qpos: np.ndarray | None = None
    keypoints: np.ndarray | None = None
    object_q: np.ndarray | None = None
    contacts: np.ndarray | None = None
    moved_contacts: np.ndarray | None = None
    penetration: np.ndarray | None = None
    grasp_contacts: int = 0
    grasp_penetration: float = 0.0
    duration: float = 0.0
    frame_dt: float = 0.0


@dataclass(frozen=True)
class Placement:
    """Phase 1's result: the wrist poses of a plan that leave the open hand clear.

    Attributes:
        grasp_q: (6,) wrist joints of the grasp pose (backed off until clear).
        pre_q: (6,) wrist joints of the pre-grasp pose (``standoff`` further out).
    """

    grasp_q: np.ndarray
    pre_q: np.ndarray


@dataclass(frozen=True)
class Grasp:
    """The grasp phase's result (approach, close, settle).

    Attributes:
        moved_contacts: contacts with the moved part once settled.
        penetration: deepest hand-object penetration then, m.
    """

    moved_contacts: int
    penetration: float


class SequenceSimulator:
    """One object, one joint, one compiled scene with the mounted hand; runs many attempts.

    An attempt (:meth:`run`) places the hand (phase 1), approaches, closes and settles (2-4),
    manipulates and holds (5-6, :func:`~haoi_envs.data.synthesis_motion.manipulate`), then checks
    the recording; :attr:`contact_readout` reads the contacts along the way.

    Args:
        obj: the articulated object.
        joint: index of the joint the sequences move.
        shape: (10,) hand shape (``None``: mean hand).
        config: synthesis settings.
    """

    def __init__(self, obj, joint: int, shape: np.ndarray | None = None,
                 config: SynthesisConfig | None = None):  # fmt: skip
        self.obj, self.joint = obj, int(joint)
        self.config = config or SynthesisConfig()
        self.shape = np.zeros(10) if shape is None else np.asarray(shape, dtype=np.float64)
        spec = obj.joints[self.joint]
        self.joint_type = spec.type
        self.axis = obj.joint_axis_world(self.joint, None)  # (3,)
        self.origin = obj.joint_origin_world(self.joint, None)  # (3,)
        self.mount = mount_rotation(self.axis)
        self.scene = ManipulationScene(obj, MountedManoEmbodiment(self.mount, self.shape))
        m = self.model = self.scene.model
        self.data = mujoco.MjData(m)
        s = self.scene
        self.moved_part = obj.part_index(spec.part)
        self.wrist_adr = s.wrist_qpos_adr
        self.finger_adr = s.hand_qpos_adr[6:]
        self.act = s.actuator_ids
        if not np.array_equal(self.act, np.arange(m.nu)):
            raise InvalidArgumentError("expected the hand's 27 actuators to be the model's only")
        self.lo, self.hi = (float(v) for v in obj.joint_ranges[self.joint])
        self.tol = SUCCESS_TOLERANCE[self.joint_type]
        self.contact_readout = ContactReadout(s, self.moved_part)

    # ------------------------------------------------------------------ one attempt
    def run(self, plan: GraspPlan, q_start: np.ndarray, q_goal: np.ndarray,
            observer=None) -> Attempt:  # fmt: skip
        """Simulates one attempt and checks it (see the module docstring): place, grasp,
        manipulate, check.

        Args:
            plan: the grasp.
            q_start: (J,) joint state at the start.
            q_goal: (J,) goal joint state.
            observer: optional ``observer(phase, model, data)`` called after the pre-grasp
                placement (``"pre"``), the grasp (``"grasped"``) and the end (``"end"``).
        """
        m, d = self.model, self.data
        self._ctrl = np.empty(m.nu)  # the targets, carried from phase to phase
        placed = self._place(plan, q_start)
        if isinstance(placed, Attempt):
            return placed
        warn0 = self._warnings()
        if observer is not None:
            observer("pre", m, d)
        grasp = self._grasp(plan, placed, warn0)
        if isinstance(grasp, Attempt):
            return grasp
        if observer is not None:
            observer("grasped", m, d)
        rec = manipulate(self, plan, placed.grasp_q, q_goal, self._ctrl)
        if observer is not None:
            observer("end", m, d)
        if self._warnings() != warn0 or not np.isfinite(d.qpos).all():
            return Attempt(False, REJECT_DIVERGED, "diverged while manipulating")
        return self._check(rec, grasp, q_goal)

    def _place(self, plan: GraspPlan, q_start: np.ndarray) -> Placement | Attempt:
        """Phase 1: the grasp pose backed off along the approach until the open hand is clear of
        everything, and the pre-grasp pose; the hand is put at the pre-grasp pose."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.scene.set_object_q(d, q_start)
        grasp_q = self._clear(plan, plan.fingers_open, 0.0)
        if grasp_q is None:
            return Attempt(False, REJECT_GRASP_FAILED, "no collision-free grasp pose")
        pre_q = self._clear(plan, plan.fingers_open, self.config.standoff, base=grasp_q)
        if pre_q is None:
            return Attempt(False, REJECT_GRASP_FAILED, "no collision-free pre-grasp pose")
        d.qpos[self.wrist_adr] = pre_q
        d.qpos[self.finger_adr] = plan.fingers_open
        self.scene.set_object_q(d, q_start)
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        return Placement(grasp_q, pre_q)

    def _grasp(self, plan: GraspPlan, placed: Placement, warn0: int) -> Grasp | Attempt:
        """Phases 2-4: approach the grasp pose, close the fingers (pressing), settle."""
        cfg = self.config
        m, d = self.model, self.data
        dt = m.opt.timestep
        pre_q, grasp_q = placed.pre_q, placed.grasp_q
        n_app = max(1, round(cfg.approach_s / dt))
        n_close = max(1, round(cfg.close_s / dt))
        n_settle = max(1, round(cfg.settle_s / dt))
        ctrl = self._ctrl
        s_app = smoothstep(np.arange(1, n_app + 1) / n_app)
        for k in range(n_app):
            ctrl[:6] = pre_q + (grasp_q - pre_q) * s_app[k]
            ctrl[6:] = plan.fingers_open
            d.ctrl[:] = ctrl
            mujoco.mj_step(m, d)
        fo, fc = plan.fingers_open, plan.fingers_closed
        press_local = self.mount.T @ plan.press
        for k in range(n_close):
            u = (k + 1) / n_close
            ctrl[:3] = grasp_q[:3] + press_local * u
            ctrl[6:] = fo + (fc - fo) * u
            d.ctrl[:] = ctrl
            mujoco.mj_step(m, d)
        mujoco.mj_step(m, d, nstep=n_settle)
        if self._warnings() != warn0 or not np.isfinite(d.qpos).all():
            return Attempt(False, REJECT_DIVERGED, "diverged while grasping")
        mujoco.mj_forward(m, d)
        _, g_moved, g_pen = self.contact_readout.measure(d)
        if g_moved == 0:
            return Attempt(False, REJECT_GRASP_FAILED, "no contact with the part after closing",
                           grasp_contacts=0, grasp_penetration=g_pen)  # fmt: skip
        return Grasp(g_moved, g_pen)

    def _check(self, rec: Recording, grasp: Grasp, q_goal: np.ndarray) -> Attempt:
        """The recorded attempt, accepted or rejected by the checks (goal reached, contact kept,
        penetration bounded)."""
        cfg = self.config
        j = self.joint
        reason, detail = "", ""
        err = abs(float(rec.object_q[-1, j]) - float(q_goal[j]))
        gap = _longest_run(rec.moved_contacts == 0)
        if err > self.tol:
            reason = REJECT_GOAL_NOT_REACHED
            detail = f"ended {err:.3f} from the goal (tolerance {self.tol:.3f})"
        elif gap > cfg.max_contact_gap:
            reason, detail = REJECT_LOST_CONTACT, f"no contact with the part for {gap} frames"
        elif rec.penetration.max() > cfg.penetration_limit:
            reason = REJECT_PENETRATION
            detail = f"penetration {1000 * rec.penetration.max():.1f} mm"
        return Attempt(
            ok=not reason,
            reason=reason,
            detail=detail,
            hand_qpos=canonical_hand_qpos(self.mount, rec.hand_qpos),
            keypoints=rec.keypoints,
            object_q=rec.object_q,
            contacts=rec.contacts,
            moved_contacts=rec.moved_contacts,
            penetration=rec.penetration,
            grasp_contacts=grasp.moved_contacts,
            grasp_penetration=grasp.penetration,
            duration=rec.duration,
            frame_dt=rec.frame_dt,
        )

    def _clear(self, plan: GraspPlan, fingers: np.ndarray, standoff: float,
               base: np.ndarray | None = None, step: float = 0.002, max_back: float = 0.03
               ) -> np.ndarray | None:  # fmt: skip
        """Wrist joint values of the plan's pose moved ``standoff`` (+ back-off) along the
        approach, with the first back-off that leaves the hand clear (None if none does)."""
        m, d = self.model, self.data
        d.qpos[self.finger_adr] = fingers
        a_local = self.mount.T @ plan.approach
        c_local = self.mount.T @ plan.clear
        start = wrist_local(self.mount, plan.wrist_pos, plan.wrist_rot) if base is None else base
        for k in range(int(max_back / step) + 1):
            q = start.copy()
            q[:3] += a_local * standoff + c_local * (k * step)
            d.qpos[self.wrist_adr] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            if self.contact_readout.hand_penetration(d) < 0.0005:
                return q
        return None

    def backoff(self, plan: GraspPlan, q_start: np.ndarray) -> float | None:
        """How far (m) the open hand must back off from a plan to be collision-free (None: no
        clear pose within reach); sets the object to ``q_start``."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.scene.set_object_q(d, q_start)
        start = wrist_local(self.mount, plan.wrist_pos, plan.wrist_rot)
        q = self._clear(plan, plan.fingers_open, 0.0)
        if q is None:
            return None
        return float(np.linalg.norm(q[:3] - start[:3]))

    def fit(self, plans: list[GraspPlan], q_start: np.ndarray) -> GraspPlan | None:
        """The first plan that needs no back-off, else the one needing the least (None if none
        is clear)."""
        best, best_b = None, np.inf
        for p in plans:
            b = self.backoff(p, q_start)
            if b is None:
                continue
            if b < 1e-9:
                return p
            if b < best_b:
                best, best_b = p, b
        return best

    def _warnings(self) -> int:
        w = self.data.warning
        return sum(int(w[k].number) for k in _WARNINGS)


def _longest_run(flags: np.ndarray) -> int:
    best = cur = 0
    for f in flags:
        cur = cur + 1 if f else 0
        best = max(best, cur)
    return best


# ---------------------------------------------------------------------------- the unit generator
def task_settings(obj, seed: int) -> list[tuple[str, float, float]]:
    """The ten (task, start fraction, goal fraction) settings of an instance, jittered."""
    rng = np.random.default_rng(seed)
    out = []
    for kind, a, b in TASK_FRACTIONS:
        ja, jb = rng.uniform(-TASK_JITTER, TASK_JITTER, 2)
        a2 = float(np.clip(a + (ja if a > 0 else 0.0), 0.0, 1.0))
        b2 = float(np.clip(b + (jb if b > 0 else 0.0), 0.0, 1.0))
        out.append((kind, a2, b2))
    return out


def sampled_task_settings(seed: int, count: int) -> list[tuple[str, float, float]]:
    """``count`` (task, start fraction, goal fraction) settings drawn over the joint range.

    Openings and closings alternate (an opening first). An opening starts fully closed with
    probability :data:`OPEN_FROM_CLOSED`, otherwise 5-45% open, and ends uniformly between
    :data:`MIN_TASK_SPAN` beyond its start and :data:`MAX_OPEN_GOAL`; a closing starts fully
    open with probability :data:`CLOSE_FROM_OPEN`, otherwise 45-95% open, and ends fully closed
    with probability :data:`CLOSE_FULLY`, otherwise uniformly between 5% and
    :data:`MIN_TASK_SPAN` below its start. Across instances every amount of the range is asked
    for, in both directions.

    Args:
        seed: the instance's seed.
        count: settings to draw.
    """
    rng = np.random.default_rng([seed, 2])
    out = []
    for k in range(count):
        u = rng.random(4)
        if k % 2 == 0:
            a = 0.0 if u[0] < OPEN_FROM_CLOSED else 0.05 + 0.4 * u[1]
            b = a + MIN_TASK_SPAN + (MAX_OPEN_GOAL - a - MIN_TASK_SPAN) * u[2]
            out.append(("open", float(a), float(b)))
        else:
            a = 1.0 if u[0] < CLOSE_FROM_OPEN else 0.45 + 0.5 * u[1]
            b = 0.0 if u[2] < CLOSE_FULLY else 0.05 + (a - MIN_TASK_SPAN - 0.05) * u[3]
            out.append(("close", float(a), float(b)))
    return out


def room_fraction(
    obj, part: str, task: str, strategies: tuple[str, ...] = tuple(ROOM_STRATEGIES)
) -> float:
    """How far open (fraction of the joint range) the synthesis keeps a part for a task.

    The grasps whose fingers go round or beside the part (:data:`ROOM_STRATEGIES`) start an
    opening (or end a closing) at least that far open, so a dataset, and every model trained on
    it, holds no opening of such a part from fully closed. A part with a grasp region that needs
    no room gives 0.

    Args:
        obj: the articulated object.
        part: the moved part's name.
        task: ``"open"`` or ``"close"``.
        strategies: the strategies whose room counts (the others count as needing none).

    Returns:
        The least room over the part's grasp regions' strategies, in [0, 1) (0 without regions).
    """
    check_choice("task", task, ("open", "close"))
    for name in strategies:
        check_choice("strategy", name, tuple(ROOM_STRATEGIES))
    kinds = [strategy_for(r.label, task) for r in obj.grasp_regions if r.part == part]
    rooms = [ROOM_STRATEGIES[k] if k in strategies else 0.0 for k in kinds]
    return float(min(rooms)) if rooms else 0.0


def part_noun(obj, part: str) -> str:
    """The caption noun of a part, with its side when the object has two parts of that noun."""
    p = obj.parts[obj.part_index(part)]
    same = [q for q in obj.parts if q.noun == p.noun]
    if len(same) > 1:
        for side in ("left", "right"):
            if side in p.name:
                return f"{side} {p.noun}"
    return p.noun


@unit_generator(version="2")
def synthesize_unit(unit, config) -> object:
    """Generates one instance's sequences (the default generator of ``haoi data build``).

    Args:
        unit: the :class:`~haoi_envs.data.build.Unit`.
        config: the :class:`~haoi_envs.data.build.BuildConfig` (``grasps_per_instance``,
            ``frames``, ``targets_per_instance``, ``seed``; ``options`` may override
            :class:`SynthesisConfig` fields).

    Returns:
        A :class:`~haoi_envs.data.build.UnitResult`.
    """
    from haoi_envs.data.build import UnitResult
    from haoi_envs.objects import make_object

    t0 = time.perf_counter()
    obj = make_object(unit.category, unit.instance, variant=unit.variant or None)
    seed = unit.seed(config.seed)
    valid = list(SynthesisConfig.__dataclass_fields__)
    for k in dict(config.options):
        if k not in valid:
            from haoi_envs.errors import InvalidChoiceError

            raise InvalidChoiceError("synthesis option", k, valid)
    fields_ = dict(config.options)
    scfg = SynthesisConfig(frames=config.frames, **fields_)
    rng = np.random.default_rng(seed)
    shape = rng.normal(0.0, scfg.hand_shape_std, 10) if scfg.hand_shape_std > 0 else np.zeros(10)
    points = sample_grasp_points(obj, config.grasps_per_instance, seed=seed % (2**31))
    if scfg.task_sampling == "table":
        settings = task_settings(obj, seed)[: config.targets_per_instance]
    else:
        settings = sampled_task_settings(seed, config.targets_per_instance)
    sims: dict[int, SequenceSimulator] = {}
    records, rejected = [], []
    joint_of_part = {jt.part: k for k, jt in enumerate(obj.joints)}
    for k, gp in enumerate(points):
        j = joint_of_part[gp.part]
        if j not in sims:
            sims[j] = SequenceSimulator(obj, j, shape, scfg)
        sim = sims[j]
        kind, fa, fb = settings[k % len(settings)]
        region = obj.grasp_regions[gp.region]
        strategy = strategy_for(region.label, kind)
        if strategy in ROOM_STRATEGIES:
            room = ROOM_STRATEGIES[strategy] + 0.5 * TASK_JITTER * float(rng.random())
            fa, fb = (max(fa, room), fb) if kind == "open" else (fa, max(fb, room))
        lo, hi = sim.lo, sim.hi
        q_start = np.zeros(obj.num_joints)
        q_start[j] = lo + fa * (hi - lo)
        q_goal = q_start.copy()
        q_goal[j] = lo + fb * (hi - lo)
        seq_seed = int(seed * 1000 + k) & 0x7FFFFFFF
        srng = np.random.default_rng(seq_seed)
        plans = [plan_grasp(obj, gp, kind, q_start, srng, variant=v) for v in range(VARIANTS)]
        plan = sim.fit(plans, q_start) or plans[0]
        att = sim.run(plan, q_start, q_goal)
        if not att.ok:
            rejected.append(RejectedAttempt(att.reason, seq_seed, kind, j, region.name, att.detail))
            continue
        records.append(_record(obj, unit, sim, plan, gp, region, kind, q_start, q_goal, att,
                               shape, seq_seed))  # fmt: skip
    return UnitResult(
        tuple(records),
        tuple(rejected),
        {"joint_names": [jt.name for jt in obj.joints], "object_name": obj.name},
        time.perf_counter() - t0,
    )


def _record(obj, unit, sim: SequenceSimulator, plan: GraspPlan, gp, region, kind, q_start,
            q_goal, att: Attempt, shape, seed) -> SequenceRecord:  # fmt: skip
    from haoi_envs.hand import qpos_to_params

    hand_qpos, keypoints, q = att.hand_qpos, att.keypoints, att.object_q
    contacts, penetration = att.contacts, att.penetration
    assert (
        hand_qpos is not None
        and keypoints is not None
        and q is not None
        and contacts is not None
        and penetration is not None
    ), "a kept attempt carries its arrays"
    rot, trans, pose = qpos_to_params(hand_qpos)
    j = sim.joint
    part = gp.part
    P0 = obj.part_pose(part, q_start)
    P1 = obj.part_pose(part, q[-1])
    p0 = P0[:3, :3] @ gp.point_local + P0[:3, 3]
    p1 = P1[:3, :3] @ gp.point_local + P1[:3, 3]
    com = obj.center_of_mass(q_start)
    mesh = obj.meshes(q_start)[obj.part_index(part)]
    facts = MotionFacts(
        category=obj.category,
        part_noun=part_noun(obj, part),
        joint_type=sim.joint_type,
        start=float(q[0, j]),
        end=float(q[-1, j]),
        joint_range=(sim.lo, sim.hi),
        region_label=region.label,
        grasp_point=tuple(p0),
        part_bounds=(tuple(mesh.bounds[0]), tuple(mesh.bounds[1])),
        hand_rot=tuple(rot[0]),
        motion=tuple(p1 - p0),
    )
    text = describe(facts, seed)
    return SequenceRecord(
        hand_rot=rot,
        hand_pose=pose,
        hand_trans=trans,
        keypoints=keypoints,
        hand_qpos=hand_qpos,
        object_q=q,
        object_J=joint_vector(sim.axis, q[:, j]),
        contacts=contacts,
        penetration=penetration,
        hand_shape=shape,
        category=obj.category,
        instance=int(unit.instance),
        variant=obj.variant,
        joint=j,
        task=kind,
        start=q_start,
        goal=q_goal,
        grasp_point=p0,
        grasp_part=part,
        grasp_region=region.name,
        grasp_label=region.label,
        grasp_dir=p0 - com,
        caption=text.caption,
        instruction=text.instruction,
        seed=seed,
        timestep=att.frame_dt,
    )


# mypy does not model attributes set on functions (python/mypy#2087); build.py reads this one
# with getattr.
