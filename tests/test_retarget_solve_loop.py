"""The per-frame solver's parts: the QP's terms (``IKProblem``) and its steps (``SolveLoop``)."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import pytest

from haoi_envs.mjcf import OBJECT_CONAFFINITY, OBJECT_CONTYPE, MjcfFragment
from robots.retarget import RetargetConfig
from robots.retarget.frame_solver import FrameSolver
from robots.retarget.ik_problem import other_collision_geoms
from robots.shadow.model import build_shadow_scene

BOX = MjcfFragment(worldbody=(
    '<body name="obj/box" pos="0.15 0 0.2">'
    '<joint name="obj/slide" type="slide" axis="0 0 1" range="-0.1 0.1"/>'
    '<geom name="obj/box_geom" type="box" size="0.1 0.1 0.02" '
    f'contype="{OBJECT_CONTYPE}" conaffinity="{OBJECT_CONAFFINITY}"/></body>'
))  # fmt: skip


def test_the_solver_stacks_its_problems_terms():
    solver = FrameSolver(RetargetConfig(scale=1.0))
    p = solver.problem
    assert solver.keypoint_task is p.keypoint_task and solver.limits is p.limits
    assert solver.posture_task is p.regularisation.task
    assert p.constraints == [] and len(p.limits) == 2  # the hand alone: nothing frozen
    tasks, limits = p.stack(free=False, penetrating=True)  # no push-out task to add
    assert tasks == [p.keypoint_task, p.orientation_task, p.regularisation.task]
    assert limits == p.limits
    frames = FrameSolver(RetargetConfig(scale=1.0, keypoint_task="frame_tasks")).problem
    assert frames.frame_task_set is not None and len(frames.keypoint_tasks) == 21


def test_an_object_adds_a_collision_limit_that_free_steps_leave_out():
    model, names = build_shadow_scene([BOX])
    assert other_collision_geoms(model, names) == ["floor", "obj/box_geom"]
    p = FrameSolver(RetargetConfig(scale=1.0), model=model, names=names).problem
    assert isinstance(p.limits[2], mink.CollisionAvoidanceLimit)
    assert len(p.constraints) == 1  # the box's slide is frozen
    assert p.stack(free=True, penetrating=False)[1] == p.limits[:2]
    assert p.stack(free=False, penetrating=False)[1] == p.limits


def test_the_loop_stops_at_once_on_reached_targets():
    solver = FrameSolver(RetargetConfig(scale=1.0))
    q0 = solver.configuration.data.qpos.copy()
    reached = solver.keypoint_task.positions(solver.configuration).copy()
    assert solver._set_targets(reached)
    assert solver.loop.iterate(10) == (1, True)  # the first step moves no site
    np.testing.assert_allclose(solver.configuration.data.qpos, q0, atol=1e-9)
    assert not solver.loop.check_penetration() and not solver._penetrating  # no push-out task


def _hand_near(model, names, wrist_tz: float):
    """The hand at rest, lifted ``wrist_tz`` metres; its collision limit (2 cm detection)."""
    from robots.retarget.hand_contacts import HandContacts
    from robots.retarget.object_terms import MarginCollisionLimit

    data = mujoco.MjData(model)
    data.qpos[model.joint(names.wrist_joint_names[2]).qposadr[0]] = wrist_tz
    mujoco.mj_forward(model, data)
    hand = np.array([model.geom(n).id for n in names.collision_geom_names])
    return data, MarginCollisionLimit(HandContacts(model, hand, 0.02), min_distance=0.001)


def _contacts(limit, data) -> list[tuple[tuple[int, int], np.ndarray, float]]:
    """(geom pair, point, signed distance) of each contact within the limit's detection."""
    idx = limit.contacts.detect(data)
    con = data.contact
    return [
        (tuple(int(g) for g in con.geom[k]), con.pos[k].copy(), float(con.dist[k])) for k in idx
    ]


@pytest.mark.parametrize("wrist_tz", [0.03, 0.17])  # fingers near the floor / on the box
def test_contact_gradients_are_the_distances_derivatives(wrist_tz):
    """``contact_gradients`` (the collision limit's and the push-out task's rows) against finite
    differences of the contacts' signed distances; the world body's side contributes nothing."""
    from robots.retarget.hand_contacts import contact_gradients

    model, names = build_shadow_scene([BOX])
    data, limit = _hand_near(model, names, wrist_tz)
    idx = limit.contacts.detect(data)
    assert len(idx) >= 10
    grad = contact_gradients(model, data, idx)
    assert grad.shape == (len(idx), model.nv) and np.isfinite(grad).all()
    G = limit.compute_qp_inequalities(mink.Configuration(model, data.qpos.copy()), 0.01).G
    # The limit's rows are these, negated, on the hand's dofs; the box's slide (frozen in the
    # IK) is left zero there.
    slide = model.joint("obj/slide").dofadr[0]
    hand_dofs = np.arange(model.nv) != slide
    np.testing.assert_allclose(G[:, hand_dofs], -grad[:, hand_dofs], atol=1e-12)
    assert not G[:, slide].any()
    assert (grad[:, slide] != 0).any() == (wrist_tz > 0.1)  # the box's contacts move with it
    world = (model.geom_bodyid[data.contact.geom[idx]] == 0).any(axis=1)
    assert world.any() == (wrist_tz < 0.1)  # the floor's contacts are in the first case only
    before = _contacts(limit, data)
    rng = np.random.default_rng(0)
    dq = 1e-5 * rng.standard_normal(model.nv)
    mujoco.mj_integratePos(model, data.qpos, dq, 1.0)
    mujoco.mj_forward(model, data)
    after = _contacts(limit, data)
    pred, actual = [], []
    for r, (pair, x, dist) in enumerate(before):  # the same pair's contact nearest to x
        near = [(np.linalg.norm(y - x), e) for q, y, e in after if q == pair]
        if near and min(near)[0] < 1e-4:
            pred.append(grad[r] @ dq)
            actual.append(min(near)[1] - dist)
    assert len(pred) >= 10
    pred, actual = np.array(pred), np.array(actual)
    assert np.abs(actual).max() > 1e-7  # the step moved the hand
    np.testing.assert_allclose(pred, actual, atol=1e-3 * np.abs(actual).max())


def test_the_push_out_stops_once_it_stalls_or_is_out(monkeypatch):
    """The object mode's cold start pushes out in rounds until no overlap is deeper than the
    tolerance, or a round takes less than ``PUSH_OUT_PROGRESS`` off the overlaps' total depth
    beyond it, or ``init_iters`` steps."""
    from robots.retarget import solve_loop as sl

    loop = FrameSolver(RetargetConfig(scale=1.0, init_iters=60)).loop
    rounds: list[int] = []

    def iterate(iters, step_tol=None, free=False):
        if iters == sl.PUSH_OUT_STEPS and step_tol == 0.0:  # a push-out round
            rounds.append(iters)
            return iters, True
        return 3 if free else 2, True  # the free convergence, the refinement

    def run(depths):
        rounds.clear()
        seen = iter(depths)
        monkeypatch.setattr(loop, "iterate", iterate)
        monkeypatch.setattr(loop, "overlap_excess", lambda: next(seen))
        steps, ok = loop.cold_start_object()
        assert ok and steps == 3 + 2 + sl.PUSH_OUT_STEPS * len(rounds)
        return len(rounds)

    gain = sl.PUSH_OUT_PROGRESS
    assert run([0.0]) == 0  # nothing inside: no push-out
    assert run([0.01, 0.004, 0.001, 0.0]) == 3  # pushed out in three rounds
    assert run([0.011, 0.002, 0.002 - 0.5 * gain]) == 2  # the second round gained too little
    assert run([0.05 - k * 1e-3 for k in range(13)]) == 12  # up to init_iters steps


def test_contact_gradients_leave_the_frozen_bodies_out():
    """With the hand's bodies as the moving ones, the gradients are the full ones on the hand's
    dofs and zero on the object's (which the IK freezes)."""
    from robots.retarget.hand_contacts import contact_gradients, hand_bodies

    model, names = build_shadow_scene([BOX])
    data, limit = _hand_near(model, names, 0.17)
    idx = limit.contacts.detect(data)
    hand = np.array([model.geom(n).id for n in names.collision_geom_names])
    moving = hand_bodies(model, hand)
    assert not moving[0] and not moving[model.body("obj/box").id] and moving.sum() >= 15
    full = contact_gradients(model, data, idx)
    part = contact_gradients(model, data, idx, moving)
    slide = model.joint("obj/slide").dofadr[0]
    keep = np.arange(model.nv) != slide
    np.testing.assert_array_equal(part[:, keep], full[:, keep])
    assert (full[:, slide] != 0).any() and not part[:, slide].any()


def test_the_limit_and_the_push_out_share_one_detection_per_configuration(monkeypatch):
    """``HandContacts`` detects once per ``qpos``: the collision limit's rows and the push-out's
    overlaps (its contacts closer than 0) come from that one call, and the overlaps' distances
    are those a collision without margins finds."""
    from robots.retarget.object_terms import PenetrationTask

    model, names = build_shadow_scene([BOX])
    data, limit = _hand_near(model, names, 0.02)  # the hand 5 mm into the floor
    contacts = limit.contacts
    push = PenetrationTask(contacts, cost=10.0)
    conf = mink.Configuration(model, data.qpos.copy())
    calls = []
    collide = mujoco.mj_collision
    monkeypatch.setattr(mujoco, "mj_collision", lambda m, d: (calls.append(1), collide(m, d)))
    dist, grad = contacts.at(conf)
    over, rows = push.overlaps(conf)
    G = limit.compute_qp_inequalities(conf, 0.01).G
    assert len(calls) == 1  # one detection served the three
    assert (dist < 0).any() and (dist >= 0).any() and len(over) == int((dist < 0).sum())
    np.testing.assert_array_equal(rows, grad[dist < 0])
    np.testing.assert_array_equal(G, -grad)
    jac, res, _ = push.compute_qp_residual(conf)
    np.testing.assert_array_equal(jac, 10.0 * rows)
    np.testing.assert_array_equal(res, -10.0 * over)
    assert len(calls) == 1
    # Without margins, MuJoCo finds the same overlaps of the hand's geoms.
    collide(model, conf.data)
    c = conf.data.contact
    hand = np.zeros(model.ngeom, dtype=bool)
    hand[[model.geom(n).id for n in names.collision_geom_names]] = True
    plain = [float(c.dist[k]) for k in range(conf.data.ncon)
             if c.dist[k] < 0 and (hand[c.geom[k, 0]] or hand[c.geom[k, 1]])]  # fmt: skip
    np.testing.assert_allclose(np.sort(over), np.sort(plain), atol=1e-12)
    # Another configuration: detected again.
    q = conf.q.copy()
    q[model.joint(names.wrist_joint_names[2]).qposadr[0]] += 0.05  # lifted off the floor
    conf.update(q)
    calls.clear()
    dist2, _ = contacts.at(conf)
    assert len(calls) == 1 and len(push.overlaps(conf)[0]) == 0
    assert contacts.at(conf)[0] is dist2 and len(calls) == 1
    contacts.forget()
    contacts.at(conf)
    assert len(calls) == 2


def test_the_overlap_excess_sums_each_pairs_depth_beyond_the_tolerance():
    from types import SimpleNamespace

    from robots.retarget import solve_loop as sl

    solver = FrameSolver(RetargetConfig(scale=1.0))
    tol = sl.PENETRATION_TOLERANCE

    def loop_with(dist):
        problem = SimpleNamespace(penetration_task=_Overlaps(dist))
        return sl.SolveLoop(problem, solver.configuration, solver.config, solver._site_ids)

    loop = loop_with([-0.003, -0.2 * tol, -0.001])
    assert loop.overlap_excess() == pytest.approx(0.003 - tol + 0.001 - tol)
    assert loop.penetrating and loop.check_penetration()
    loop = loop_with([-0.5 * tol, 0.002])
    assert loop.overlap_excess() == 0.0 and not loop.penetrating
    assert not solver.loop.check_penetration()  # no push-out task (the hand alone): never


class _Overlaps:
    """A push-out task stand-in whose overlaps are the given signed distances (m)."""

    def __init__(self, dist):
        self.dist = np.asarray(dist, dtype=np.float64)

    def overlaps(self, configuration):
        return self.dist, np.zeros((len(self.dist), configuration.model.nv))
