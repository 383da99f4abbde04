"""Object-aware retargeting terms (``RetargetConfig(mode="object")``).

Keypoints alone do not transfer a grasp of a small part: the ShadowHand is larger than the
MANO-like hand, its thumb opposes differently, and a few millimetres decide whether a pinch holds.
On top of the plain keypoint IK, the ``"object"`` mode retargets what the human hand did *to the
object* (``robots.retarget.retargeter`` wires the terms in):

1. **The object at the frame's joint state.** The IK model's object joints follow the sequence,
   so the collision limit keeps the hand out of the part where the part really is (the plain
   mode keeps the object at rest: its limit guards the wrong place, and a lifted lid or arm ends
   up 5-10 mm inside the hand). :class:`MarginCollisionLimit` takes the pairs from MuJoCo's own
   collision detection, the hand's finger-against-finger pairs included (a pinch otherwise puts
   the thumb inside the index, which the physics then flings apart).
2. **A converged first frame, out of the part.** The env starts the hand at the first frame. From
   the analytic wrist alignment the fingers must curl round the part, which the collision limit
   forbids (the plain cold start stops there, up to 40 mm off): the first frame is converged
   without the limit, then refined with it, and :class:`PenetrationTask` pushes out what is left
   inside (it also runs in any later frame where the moving part entered the hand).
3. **Where the env starts the object.** A tracked sequence starts its object at the task's
   ``start``, which can differ from the source's first frame (the human's grasp moved a light
   part before recording: up to 0.6 rad on scissors). The hand targets are carried rigidly with
   the moved part from its source pose to its pose at the anticipated joint value
   ``q_s(t) + (start - q_s(0)) (1 - progress(t))``, so the first frame grasps the part where the
   env puts it and the offset fades out as the joint reaches the source's end.
4. **Contacts relative to the surface.** For each finger segment (distal and middle phalanges)
   whose human capsule is within ``contact_distance`` of the moved part (its signed distance),
   a :class:`ContactTask` target puts the ShadowHand capsule's nearest axis point at the source
   contact point pushed out along the surface normal by the robot capsule's radius plus
   ``contact_gap``: the robot touches where the human touched, with its own finger thickness.
5. **A grip.** The output joint positions press the contacting fingers ``contact_press`` into
   the surface along the normal (:meth:`ObjectTerms.press_offsets`, thumb included, ramped in
   over the first frames) so that the position servos hold the part.

Signed distances come from the object's analytic primitives (``PartSdf`` of the moved part),
evaluated in the part's frame for all frames at once; normals by central differences. Lengths in
metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mink
import mujoco
import numpy as np

from haoi_envs.mjcf import OBJECT_PREFIX
from haoi_envs.objects.start_anchor import anchored_to_start
from robots.retarget.errors import RetargetInputError
from robots.retarget.hand_contacts import HandContacts

if TYPE_CHECKING:
    from haoi_envs.objects import ArticulatedObject
    from haoi_envs.objects.part_sdf import PartSdf
    from robots.shadow.names import ShadowNames

SEGMENTS: tuple[tuple[str, int, int, bool, float, str], ...] = (
    ("thumb_distal", 3, 4, True, 0.0084, "C_thdistal"),
    ("index_distal", 7, 8, True, 0.0070, "C_ffdistal"),
    ("middle_distal", 11, 12, True, 0.0072, "C_mfdistal"),
    ("ring_distal", 15, 16, True, 0.0067, "C_rfdistal"),
    ("little_distal", 19, 20, True, 0.0059, "C_lfdistal"),
    ("thumb_middle", 2, 3, False, 0.0091, "C_thmiddle"),
    ("index_middle", 6, 7, False, 0.0079, "C_ffmiddle"),
    ("middle_middle", 10, 11, False, 0.0078, "C_mfmiddle"),
    ("ring_middle", 14, 15, False, 0.0072, "C_rfmiddle"),
    ("little_middle", 18, 19, False, 0.0066, "C_lfmiddle"),
)
"""Finger segments that may carry a contact: ``(name, MANO-21 keypoint a, keypoint b, distal,
human capsule radius (m, the mean MANO-like hand's), ShadowHand collision geom (unprefixed))``.
The human capsule axis runs from keypoint a to b (a distal one ends one radius short of the tip
keypoint, which lies on the skin at the end of the finger)."""

SAMPLES = np.linspace(0.15, 1.0, 6)
"""Fractions along a segment's axis where the human's distance to the part is evaluated."""
NORMAL_STEP = 1e-3
"""Central-difference step of the signed-distance gradient, m."""


@dataclass(frozen=True)
class ContactPlan:
    """Per-frame contact targets of a sequence, in the moved part's frame.

    Attributes:
        active: (T, S) the human segment touches the moved part.
        fraction: (T, S) where along the segment's axis (0 at keypoint a, 1 at its end).
        target_local: (T, S, 3) where the robot capsule's axis point goes, part frame, m.
        normal_local: (T, S, 3) the part's outward unit normal there, part frame.
        human_distance: (T, S) the human capsule surface's distance to the part, m.
    """

    active: np.ndarray
    fraction: np.ndarray
    target_local: np.ndarray
    normal_local: np.ndarray
    human_distance: np.ndarray


class ObjectTerms:
    """The object-side data of the ``"object"`` mode for one object in one IK model.

    Args:
        model: the IK model (ShadowHand and the object, attached with
            :data:`~haoi_envs.mjcf.OBJECT_PREFIX`).
        names: the hand's names in ``model``.
        obj: the articulated object.
        contact_distance: a human segment within this of the part touches it, m.
        contact_gap: robot capsule surface to part surface at a contact target, m.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        names: ShadowNames,
        obj: ArticulatedObject,
        contact_distance: float,
        contact_gap: float,
    ):
        self.model = model
        self.obj = obj
        self.contact_distance = contact_distance
        self.contact_gap = contact_gap
        self.part_body = np.array(
            [
                mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBJECT_PREFIX + p.name)
                for p in obj.parts
            ]
        )
        if (self.part_body < 0).any():
            raise RetargetInputError(
                f"the model has no bodies of object {obj.name!r} with prefix 'obj/'"
            )
        self.seg_a = np.array([s[1] for s in SEGMENTS])
        self.seg_b = np.array([s[2] for s in SEGMENTS])
        self.seg_distal = np.array([s[3] for s in SEGMENTS])
        self.human_radius = np.array([s[4] for s in SEGMENTS])
        body, p0, p1, radius = [], [], [], []
        for s in SEGMENTS:
            g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, names.prefix + s[5])
            if g < 0 or int(model.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_CAPSULE):
                raise RetargetInputError(f"the ShadowHand model has no capsule {s[5]!r}")
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, model.geom_quat[g])
            axis = mat.reshape(3, 3)[:, 2] * model.geom_size[g, 1]
            body.append(int(model.geom_bodyid[g]))
            p0.append(model.geom_pos[g] - axis)
            p1.append(model.geom_pos[g] + axis)
            radius.append(float(model.geom_size[g, 0]))
        palm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, names.prefix + "palm")
        chains = []
        for b in body:  # the finger's own dofs: the segment's body up to (not incl.) the palm
            dofs: list[int] = []
            a = int(b)
            while a > 0 and a != palm:
                dofs += range(model.body_dofadr[a], model.body_dofadr[a] + model.body_dofnum[a])
                a = int(model.body_parentid[a])
            chains.append(np.array(sorted(dofs), dtype=np.int64))
        self.finger_dofs = chains  # per segment: (k,) dof indices
        self._finger_mask = np.zeros((len(chains), model.nv))  # (S, nv) 1 on the finger's dofs
        for i, chain in enumerate(chains):
            self._finger_mask[i, chain] = 1.0
        self.robot_body = np.array(body)  # (S,)
        self.robot_p0 = np.array(p0)  # (S, 3) capsule axis ends in the body frame, m
        self.robot_p1 = np.array(p1)
        self.robot_radius = np.array(radius)  # (S,), m
        self._poses0 = obj.part_poses(np.zeros(obj.num_joints))  # (P, 4, 4)
        self._scratch = mujoco.MjData(model)
        joints = [
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, OBJECT_PREFIX + j.name)
            for j in obj.joints
        ]
        self._obj_qadr = model.jnt_qposadr[joints]
        limited = model.jnt_limited[joints].astype(bool)
        self._obj_lo = np.where(limited, model.jnt_range[joints, 0], -np.inf)
        self._obj_hi = np.where(limited, model.jnt_range[joints, 1], np.inf)
        self._part_sdf: dict[int, PartSdf] = {}

    @property
    def num_segments(self) -> int:
        """Number of contact segments S."""
        return len(SEGMENTS)

    def moved_part(self, object_q: np.ndarray, joint: int | None = None) -> int:
        """Index of the part moved by ``joint`` (default: the joint that moves most)."""
        if joint is None:
            joint = int(np.argmax(np.abs(object_q[-1] - object_q[0])))
        return self.obj.part_index(self.obj.joints[joint].part)

    def part_poses(self, part: int, q: np.ndarray) -> np.ndarray:
        """(T, 4, 4) poses of one part at joint states ``q`` (T, J), object frame.

        From the IK model's kinematics (its part bodies carry the parts' frames), which is
        ~30x faster than ``ArticulatedObject.part_poses`` frame by frame.
        """
        d, body = self._scratch, int(self.part_body[part])
        out = np.zeros((len(q), 4, 4))
        out[:, 3, 3] = 1.0
        for t, qt in enumerate(q):
            d.qpos[self._obj_qadr] = np.clip(qt, self._obj_lo, self._obj_hi)
            mujoco.mj_kinematics(self.model, d)
            out[t, :3, :3] = d.xmat[body].reshape(3, 3)
            out[t, :3, 3] = d.xpos[body]
        return out

    def anticipated_q(self, object_q: np.ndarray, start: np.ndarray | None) -> np.ndarray:
        """(T, J) joint values the env's object is expected to pass through.

        ``q_s(t) + (start - q_s(0)) (1 - progress(t))``, progress the fraction of the source's
        net motion done by frame t (per joint, clipped to [0, 1]; a joint that does not move is
        kept: :func:`haoi_envs.objects.start_anchor.anchored_to_start`); ``q_s`` itself if
        ``start`` is None.
        """
        if start is None:
            return object_q
        return anchored_to_start(object_q, start)

    def carry(
        self, points: np.ndarray, source_poses: np.ndarray, target_poses: np.ndarray
    ) -> np.ndarray:
        """Moves points rigidly with a part from its source poses to its target poses.

        Args:
            points: (T, N, 3) points, object frame, m.
            source_poses: (T, 4, 4) the part's poses the points were recorded against.
            target_poses: (T, 4, 4) its poses to carry them to.

        Returns:
            (T, N, 3) carried points.
        """
        rel = target_poses @ np.linalg.inv(source_poses)  # (T, 4, 4)
        return np.einsum("tij,tnj->tni", rel[:, :3, :3], points) + rel[:, None, :3, 3]

    def _sdf_local(self, part: int, local: np.ndarray) -> np.ndarray:
        """Signed distance (N,) of part-frame points (N, 3) to the part."""
        if part not in self._part_sdf:
            from haoi_envs.objects.part_sdf import PartSdf

            self._part_sdf[part] = PartSdf((self.obj.parts[part],))
        pose0 = self._poses0[part]
        x0 = local @ pose0[:3, :3].T + pose0[:3, 3]
        return self._part_sdf[part].distances(x0, self._poses0[part : part + 1])[0]

    def contact_plan(self, keypoints: np.ndarray, part_poses: np.ndarray, part: int) -> ContactPlan:
        """Finds the human's contacts with a part and the robot's targets for them.

        Args:
            keypoints: (T, 21, 3) human keypoints (scale 1), object frame, m; non-finite frames
                get no contacts.
            part_poses: (T, 4, 4) the part's poses the keypoints were recorded against.
            part: the part's index.

        Returns:
            The plan (targets in the part's frame).
        """
        T, S, K = len(keypoints), self.num_segments, len(SAMPLES)
        kp = np.where(np.isfinite(keypoints), keypoints, 0.0)
        inv = np.linalg.inv(part_poses)
        local = np.einsum("tij,tnj->tni", inv[:, :3, :3], kp) + inv[:, None, :3, 3]
        a, b = local[:, self.seg_a], local[:, self.seg_b]  # (T, S, 3)
        u = b - a
        length = np.linalg.norm(u, axis=-1, keepdims=True)
        u_hat = u / np.maximum(length, 1e-9)
        end = np.where(self.seg_distal[None, :, None], b - u_hat * self.human_radius[:, None], b)
        axis = a[:, :, None] + SAMPLES[None, None, :, None] * (end - a)[:, :, None]  # (T,S,K,3)
        d_all = self._sdf_local(part, axis.reshape(-1, 3)).reshape(T, S, K)
        surface = d_all - self.human_radius[None, :, None]  # capsule surface to part, m
        k = np.argmin(surface, axis=2)  # (T, S)
        ti, si = np.meshgrid(np.arange(T), np.arange(S), indexing="ij")
        dist = surface[ti, si, k]
        d0 = d_all[ti, si, k]
        x = axis[ti, si, k]  # (T, S, 3)
        # The normal (central differences) where it matters: near the part.
        near = dist < self.contact_distance
        n = np.zeros((T, S, 3))
        if near.any():
            h = NORMAL_STEP
            xs = x[near]
            offsets = np.concatenate([h * np.eye(3), -h * np.eye(3)])  # (6, 3)
            sdf = self._sdf_local(part, (xs[None] + offsets[:, None]).reshape(-1, 3))
            sdf = sdf.reshape(6, -1)
            n[near] = ((sdf[:3] - sdf[3:]) / (2 * h)).T
        n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-9)
        push = self.robot_radius[None, :] + self.contact_gap - d0
        target = x + n * push[..., None]
        valid = np.isfinite(keypoints).all(axis=(1, 2))[:, None]
        active = valid & near & np.isfinite(target).all(axis=-1) & (np.abs(n).sum(-1) > 0)
        return ContactPlan(
            active=active, fraction=SAMPLES[k], target_local=target, normal_local=n,
            human_distance=dist,
        )  # fmt: skip

    def press_offsets(
        self, jac: np.ndarray, normals: np.ndarray, segments: np.ndarray, depth: float
    ) -> np.ndarray:
        """Finger joint offsets that press contact points ``depth`` into the surface.

        For contact i (segment ``s_i``, point Jacobian ``J_i``, outward normal ``n_i``) the
        finger's own joints move by the least-norm step that moves the point by ``-depth n_i``
        to first order, ``dq = -depth g^T / |g|^2`` with ``g = n_i^T J_i`` over those joints (the
        physics' position servos then press with their stiffness times that offset, the thumb
        included, where the demos builder's ``squeeze`` flexes the four fingers by a fixed
        angle).

        Args:
            jac: (3C, nv) the contact points' Jacobians (rows ``3i:3i+3`` for contact i).
            normals: (C, 3) outward unit normals of the part there.
            segments: (C,) their segment indices.
            depth: press depth, m.

        Returns:
            (nv,) dof offsets, rad (zero outside the contacting fingers).
        """
        nv = jac.shape[1]
        g = np.einsum("ci,cin->cn", normals, jac.reshape(-1, 3, nv)) * self._finger_mask[segments]
        gg = np.einsum("cn,cn->c", g, g)
        ok = gg > 1e-10
        return -depth * (g[ok] / gg[ok, None]).sum(axis=0)


class ContactTask(mink.Task):
    """Contact task on the ShadowHand's finger capsules, one target per contact.

    Each active contact i has a capsule (axis ends ``a_i``, ``b_i`` fixed in its body) and a
    target ``x*_i``: the source contact point on the part's surface pushed out along the normal by
    the robot capsule's radius plus the gap. Its residual is ``e_i = c_i(q) - x*_i`` (3, m) with
    ``c_i`` the point of the capsule's axis nearest to the target, recomputed at every step, so the
    robot finger touches the part where the human's did with whichever point of its (longer)
    phalanx reaches it. Huber-weighted like the keypoint task: a contact farther than
    ``robust_delta`` off pulls no harder than one at ``robust_delta``. Jacobian: ``d c_i / d q``
    from ``mj_jac`` at the body point.

    Attributes:
        last_jacobians: ``(idx, jac)``: the active contacts and their (3C, nv) Jacobians at the
            last QP step since :meth:`set_contacts` (None before one); the retargeter's press
            reuses them for the frame's solution, one step later.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        bodies: np.ndarray,
        p0: np.ndarray,
        p1: np.ndarray,
        cost: float,
        robust_delta: float = 0.0,
    ):
        """Creates the task.

        Args:
            model: the MuJoCo model.
            bodies: (S,) body of each capsule.
            p0: (S, 3) one end of each capsule's axis, body frame, m.
            p1: (S, 3) the other end.
            cost: cost per active contact (1/m).
            robust_delta: Huber threshold (m); 0 gives plain least squares.
        """
        self.bodies = np.asarray(bodies, dtype=np.int64)
        s = len(self.bodies)
        super().__init__(cost=np.full(3 * s, cost), gain=1.0, lm_damping=0.0)
        self.k = 3 * s
        self._base = float(cost)
        self.robust_delta = float(robust_delta)
        self._p0 = np.asarray(p0, dtype=np.float64)
        self._p1 = np.asarray(p1, dtype=np.float64)
        self._jac = np.zeros((3, model.nv))
        self._target = np.zeros((s, 3))
        self.active = np.zeros(s, dtype=bool)
        self.last_jacobians: tuple[np.ndarray, np.ndarray] | None = None

    def set_contacts(self, target: np.ndarray, active: np.ndarray) -> None:
        """Sets the contacts of the next solve (and forgets :attr:`last_jacobians`).

        Args:
            target: (S, 3) world targets of the capsule axes, m.
            active: (S,) which contacts count.
        """
        self._target[:] = target
        self.active = np.asarray(active, dtype=bool).copy()
        self.last_jacobians = None

    def nearest_points(self, configuration: mink.Configuration, idx: np.ndarray) -> np.ndarray:
        """(len(idx), 3) world points of capsules ``idx`` nearest to their targets, m."""
        d = configuration.data
        b = self.bodies[idx]
        rot = d.xmat[b].reshape(-1, 3, 3)
        a = d.xpos[b] + (rot @ self._p0[idx, :, None])[..., 0]
        u = (rot @ (self._p1[idx] - self._p0[idx])[..., None])[..., 0]
        t = ((self._target[idx] - a) * u).sum(1) / np.maximum((u * u).sum(1), 1e-12)
        return a + np.clip(t, 0.0, 1.0)[:, None] * u

    def jacobians(
        self, configuration: mink.Configuration, idx: np.ndarray, pts: np.ndarray | None = None
    ) -> np.ndarray:
        """(3C, nv) Jacobians of the nearest points ``pts`` (computed if None) of contacts
        ``idx`` (rows ``3i:3i+3``)."""
        m, d = configuration.model, configuration.data
        if pts is None:
            pts = self.nearest_points(configuration, idx)
        jac = np.zeros((3 * len(idx), m.nv))
        for r, (p, i) in enumerate(zip(pts, idx, strict=True)):
            mujoco.mj_jac(m, d, jac[3 * r : 3 * r + 3], None, p, int(self.bodies[i]))
        return jac

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        e = np.zeros((len(self.bodies), 3))
        idx = np.flatnonzero(self.active)
        if len(idx):
            e[idx] = self.nearest_points(configuration, idx) - self._target[idx]
        return e.ravel()

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        m, d = configuration.model, configuration.data
        out = np.zeros((self.k, m.nv))
        idx = np.flatnonzero(self.active)
        if len(idx):
            pts = self.nearest_points(configuration, idx)
            for p, i in zip(pts, idx, strict=True):
                mujoco.mj_jac(m, d, self._jac, None, p, int(self.bodies[i]))
                out[3 * i : 3 * i + 3] = self._jac
        return out

    def compute_qp_residual(
        self, configuration: mink.Configuration
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """``(w J, -w e, 0)`` over the active contacts only, ``w`` the Huber-weighted cost."""
        idx = np.flatnonzero(self.active)
        pts = self.nearest_points(configuration, idx)
        jac = self.jacobians(configuration, idx, pts)
        self.last_jacobians = (idx, jac)
        err = pts - self._target[idx]
        w = np.full(len(idx), self._base)
        if self.robust_delta > 0.0:
            dist = np.linalg.norm(err, axis=1)
            w *= np.sqrt(np.minimum(1.0, self.robust_delta / np.maximum(dist, 1e-12)))
        w3 = np.repeat(w, 3)
        return w3[:, None] * jac, -w3 * err.ravel(), 0.0


class PenetrationTask(mink.Task):
    """Soft push-out of hand geoms that overlap the scene or each other.

    The collision limit only forbids going deeper: a frame that starts inside the part (the
    first frame after a collision-free convergence, or the part moving into the hand) stays
    inside. MuJoCo's own collision detection (``mj_collision``: broadphase, the model's contact
    pairs and filters; shared with the collision limit through
    :class:`~robots.retarget.hand_contacts.HandContacts`) finds the overlapping pairs that
    involve a hand geom; each contributes the residual ``e = d(q)`` (m, < 0, the contact's
    signed distance) with the Jacobian ``d d / d q = n^T (J_2(p) - J_1(p))`` at the contact
    point ``p`` along its normal ``n`` (geom 1 to geom 2), which pushes the pair apart.
    """

    def __init__(self, contacts: HandContacts, cost: float):
        """Creates the task.

        Args:
            contacts: the hand's contacts (those closer than 0 are the overlaps).
            cost: cost per overlapping pair (1/m).
        """
        super().__init__(cost=np.zeros(1), gain=1.0, lm_damping=0.0)
        self.k = 0
        self.contacts = contacts
        self._base = float(cost)

    def overlaps(self, configuration: mink.Configuration) -> tuple[np.ndarray, np.ndarray]:
        """Signed distances (C,) m and their gradients (C, nv) of the overlapping pairs that
        involve a hand geom, at the configuration (its kinematics must be current)."""
        dist, grad = self.contacts.at(configuration)
        sel = dist < 0.0
        return dist[sel], grad[sel]

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        return self.overlaps(configuration)[0]

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        return self.overlaps(configuration)[1]

    def compute_qp_residual(
        self, configuration: mink.Configuration
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """``(w J, -w e, 0)`` over the overlapping pairs."""
        dist, rows = self.overlaps(configuration)
        return self._base * rows, -self._base * dist, 0.0


class MarginCollisionLimit(mink.Limit):
    """Collision avoidance from MuJoCo's own collision detection, with margins.

    The same velocity-damper constraint as ``mink.CollisionAvoidanceLimit`` (for each close pair,
    ``-d'(q) dq <= gain (d - d_min) / dt``, or ``<= 0`` once closer than ``d_min``; ``d`` the
    signed distance, ``d'`` its gradient along the contact normal) over the contacts that
    ``mj_collision`` finds within the detection distance of a hand geom
    (:class:`~robots.retarget.hand_contacts.HandContacts`): the object and floor geoms (the
    model's collision filters) and the hand's own contact pairs. One C call does the broadphase
    and the narrowphase that mink's limit does pair by pair in Python, which matters when the hand
    works on the part (tens of pairs within reach at every step).
    """

    def __init__(self, contacts: HandContacts, min_distance: float, gain: float = 0.85):
        """Creates the limit.

        Args:
            contacts: the hand's contacts within the detection distance.
            min_distance: clearance kept, m.
            gain: velocity-damper gain, (0, 1].
        """
        self.contacts = contacts
        self.min_distance = float(min_distance)
        self.gain = float(gain)

    @property
    def detection(self) -> float:
        """Pairs closer than this are constrained, m."""
        return self.contacts.detection

    def compute_qp_inequalities(
        self, configuration: mink.Configuration, dt: float
    ) -> mink.Constraint:
        dist, grad = self.contacts.at(configuration)
        h = np.where(dist > self.min_distance, self.gain * (dist - self.min_distance) / dt, 0.0)
        return mink.Constraint(G=-grad, h=h)  # -grad: -d dist / d q
