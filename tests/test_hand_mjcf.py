"""The MuJoCo twin of the hand: compiles, is named, matches the torch keypoints, runs stably."""

from __future__ import annotations

import dataclasses
import re

import mujoco
import numpy as np
import pytest
import torch

from haoi_envs.constants import KEYPOINT_NAMES
from haoi_envs.errors import InvalidArgumentError
from haoi_envs.geometry.rotations import axis_angle_to_matrix_np, euler_xyz_to_matrix_np
from haoi_envs.hand import (
    HINGE_LIMITS,
    HINGE_NAMES,
    HandMjcf,
    ManoLikeHand,
    build_hand_fragment,
    hinges_to_pose,
    params_to_qpos,
    qpos_to_params,
)
from haoi_envs.hand import mjcf as hand_mjcf
from haoi_envs.mjcf import HAND_CONAFFINITY, HAND_CONTYPE, compose_scene

SHAPE = np.array([0.8, -0.5, 1.2, 0.3, -1.0, 0.6, -0.4, 0.9, -1.3, 0.7])


@pytest.fixture(scope="module")
def built() -> tuple[HandMjcf, mujoco.MjModel]:
    hand = build_hand_fragment(shape=SHAPE)
    return hand, mujoco.MjModel.from_xml_string(compose_scene([hand.fragment]))


def _qpos_index(model: mujoco.MjModel, names: tuple[str, ...]) -> np.ndarray:
    return np.array([model.joint(n).qposadr[0] for n in names])


def test_compiles_with_expected_elements(built):
    hand, model = built
    assert len(hand.actuator_names) == model.nu == 27
    assert len(hand.site_names) == 21
    assert hand.site_names == tuple(f"hand/kp_{n}" for n in KEYPOINT_NAMES)
    assert model.nsite == 22  # 21 keypoints and the palm site
    assert len(hand.wrist_joint_names) == 6 and len(hand.finger_joint_names) == 21
    assert hand.finger_joint_names == tuple(f"hand/{n}" for n in HINGE_NAMES)
    assert model.njnt == 27
    types = [model.joint(n).type for n in hand.wrist_joint_names]
    assert types == [mujoco.mjtJoint.mjJNT_SLIDE] * 3 + [mujoco.mjtJoint.mjJNT_HINGE] * 3
    # The 27 actuators drive the wrist then the fingers, with the joint range as ctrlrange.
    for act, joint in zip(
        hand.actuator_names, hand.wrist_joint_names + hand.finger_joint_names, strict=True
    ):
        a, j = model.actuator(act), model.joint(joint)
        assert a.trnid[0] == j.id
        assert np.allclose(a.ctrlrange, j.range)
    assert np.allclose(model.jnt_range[_joint_ids(model, hand.finger_joint_names)], HINGE_LIMITS)
    with pytest.raises(dataclasses.FrozenInstanceError):
        hand.palm_site = "x"


def _joint_ids(model: mujoco.MjModel, names: tuple[str, ...]) -> list[int]:
    return [model.joint(n).id for n in names]


def test_gains_contacts_and_mass(built):
    hand, model = built
    kp = model.actuator_gainprm[:, 0]
    assert np.allclose(kp[:3], 3000) and np.allclose(kp[3:6], 60)
    thumb = np.array([n.startswith("thumb") for n in HINGE_NAMES])
    assert np.allclose(kp[6:][thumb], 15) and np.allclose(kp[6:][~thumb], 5)
    wrist = _joint_ids(model, hand.wrist_joint_names)
    assert np.allclose(model.dof_damping[wrist], [80, 80, 80, 1.5, 1.5, 1.5])
    fingers = _joint_ids(model, hand.finger_joint_names)
    assert np.allclose(model.dof_armature[fingers], 2e-4)
    bodies = [model.body(n).id for n in hand.body_names]
    assert len(bodies) == 16 and np.allclose(model.body_gravcomp[bodies], 1.0)
    assert 0.3 < model.body_subtreemass[model.body("hand/palm").id] < 0.5
    mean = mujoco.MjModel.from_xml_string(compose_scene([build_hand_fragment().fragment]))
    assert np.isclose(mean.body_subtreemass[mean.body("hand/palm").id], hand_mjcf.HAND_MASS)
    for g in hand.geom_names:
        geom = model.geom(g)
        assert geom.contype == HAND_CONTYPE and geom.conaffinity == HAND_CONAFFINITY
        assert geom.condim == 4
        assert np.allclose(geom.solref, [0.004, 1]) and np.allclose(geom.friction, [1, 0.01, 2e-4])


def test_every_element_and_class_is_prefixed():
    hand = build_hand_fragment(prefix="lefty/")
    model = mujoco.MjModel.from_xml_string(compose_scene([hand.fragment]))
    groups = [
        (model.nbody, mujoco.mjtObj.mjOBJ_BODY),
        (model.njnt, mujoco.mjtObj.mjOBJ_JOINT),
        (model.ngeom, mujoco.mjtObj.mjOBJ_GEOM),
        (model.nsite, mujoco.mjtObj.mjOBJ_SITE),
        (model.nu, mujoco.mjtObj.mjOBJ_ACTUATOR),
    ]
    for count, obj in groups:
        for i in range(count):
            name = mujoco.mj_id2name(model, obj, i)
            if (obj == mujoco.mjtObj.mjOBJ_BODY and i == 0) or name == "floor":
                continue  # the world body and the scene's floor are not the hand's
            assert name and name.startswith("lefty/"), (obj, i, name)
    classes = re.findall(r'class="([^"]+)"', hand.fragment.default + hand.fragment.worldbody)
    assert classes and all(c.startswith("lefty/") for c in classes)
    assert set(hand.geom_names) == {
        model.geom(i).name for i in range(model.ngeom) if model.geom(i).name != "floor"
    }


def test_two_hands_coexist():
    a, b = build_hand_fragment(prefix="a/"), build_hand_fragment(prefix="b/")
    model = mujoco.MjModel.from_xml_string(compose_scene([a.fragment, b.fragment]))
    assert model.nu == 54 and model.nsite == 44


def test_sites_equal_torch_keypoints(built):
    hand, model = built
    data = mujoco.MjData(model)
    torch_hand = ManoLikeHand(dtype=torch.float64)
    rng = np.random.default_rng(0)
    wrist = _qpos_index(model, hand.wrist_joint_names)
    fingers = _qpos_index(model, hand.finger_joint_names)
    sites = [model.site(n).id for n in hand.site_names]
    for _ in range(10):
        angles = HINGE_LIMITS[:, 0] + (HINGE_LIMITS[:, 1] - HINGE_LIMITS[:, 0]) * rng.random(21)
        rot, trans = rng.normal(size=3), rng.uniform(-0.5, 0.5, size=3)
        qpos = params_to_qpos(rot, trans, hinges_to_pose(angles))
        assert np.allclose(qpos[6:], angles, atol=1e-12)
        data.qpos[wrist], data.qpos[fingers] = qpos[:6], angles
        mujoco.mj_forward(model, data)
        kp = torch_hand.keypoints(rot, hinges_to_pose(angles), trans, SHAPE).numpy()
        assert np.abs(data.site_xpos[sites] - kp).max() < 1e-5
        palm = data.body("hand/palm")
        assert np.allclose(palm.xpos, trans, atol=1e-12)
        assert np.allclose(palm.xmat.reshape(3, 3), axis_angle_to_matrix_np(rot), atol=1e-12)


def test_wrist_hinges_are_intrinsic_euler_xyz(built):
    hand, model = built
    data = mujoco.MjData(model)
    q = np.array([0.1, -0.2, 0.3, 0.7, -1.1, 2.4])
    data.qpos[_qpos_index(model, hand.wrist_joint_names)] = q
    mujoco.mj_forward(model, data)
    palm = data.body("hand/palm")
    assert np.allclose(palm.xpos, q[:3])
    assert np.allclose(palm.xmat.reshape(3, 3), euler_xyz_to_matrix_np(q[3:]))


def test_palm_site_points_out_of_the_palm(built):
    hand, model = built
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    site = data.site(hand.palm_site)
    frame = site.xmat.reshape(3, 3)
    assert np.allclose(frame[:, 2], [0, 0, -1]) and np.allclose(frame[:, 0], [1, 0, 0])
    assert 0.03 < site.xpos[0] < 0.06 and site.xpos[2] < -0.01


def test_params_qpos_round_trip():
    rng = np.random.default_rng(1)
    angles = HINGE_LIMITS[:, 0] + (HINGE_LIMITS[:, 1] - HINGE_LIMITS[:, 0]) * rng.random((4, 21))
    rot, trans = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    qpos = params_to_qpos(rot, trans, hinges_to_pose(angles))
    assert qpos.shape == (4, 27)
    r, t, p = qpos_to_params(qpos)
    assert np.allclose(axis_angle_to_matrix_np(r), axis_angle_to_matrix_np(rot))
    assert np.allclose(t, trans) and np.allclose(p, hinges_to_pose(angles))
    assert np.allclose(params_to_qpos(r, t, p), qpos)
    clipped = params_to_qpos(rot[0], trans[0], hinges_to_pose(2 * HINGE_LIMITS[:, 1]), clip=True)
    assert np.all(clipped[6:] <= HINGE_LIMITS[:, 1] + 1e-12)
    with pytest.raises(InvalidArgumentError, match=r"qpos: expected shape \(\.\.\., 27\)"):
        qpos_to_params(np.zeros(26))
    with pytest.raises(InvalidArgumentError, match="pose"):
        params_to_qpos(np.zeros(3), np.zeros(3), np.zeros(44))
    with pytest.raises(InvalidArgumentError, match=r"shape: expected shape \(10,\)"):
        build_hand_fragment(shape=np.zeros(3))


def test_random_control_is_stable(built):
    hand, model = built
    data = mujoco.MjData(model)
    data.qpos[_qpos_index(model, hand.wrist_joint_names)[2]] = 0.3
    rng = np.random.default_rng(2)
    lo, hi = model.actuator_ctrlrange.T
    steps = round(1.0 / model.opt.timestep)
    for step in range(steps):
        if step % 50 == 0:  # a new random target every 0.1 s
            data.ctrl[:] = lo + (hi - lo) * rng.random(model.nu)
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning)
    assert np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()
    assert data.time == pytest.approx(1.0)
