"""The per-frame solver's parts: the QP's terms (``IKProblem``) and its steps (``SolveLoop``)."""

from __future__ import annotations

import mink
import numpy as np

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
