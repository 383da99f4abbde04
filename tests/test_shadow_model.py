"""The floating ShadowHand model: compilation, names, scene composition, kinematics, physics."""

from __future__ import annotations

import shlex
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from haoi_envs.constants import KEYPOINT_NAMES
from haoi_envs.errors import InvalidArgumentError
from haoi_envs.mjcf import (
    CONTACT_DEFAULTS,
    HAND_CONAFFINITY,
    HAND_CONTYPE,
    OBJECT_CONAFFINITY,
    OBJECT_CONTYPE,
    MjcfFragment,
)
from robots.shadow.keypoints import KEYPOINT_BODIES, KEYPOINT_SITES
from robots.shadow.model import build_shadow_model, build_shadow_scene, build_shadow_spec
from robots.shadow.wrist_pose import rotation_xyz

BOX = MjcfFragment(
    worldbody=(
        '<body name="obj/base" pos="0.35 0 0.05">'
        f'<geom name="obj/base_geom" type="box" size="0.05 0.05 0.05" '
        f'contype="{OBJECT_CONTYPE}" conaffinity="{OBJECT_CONAFFINITY}"/>'
        '<body name="obj/lid" pos="0 0 0.05">'
        '<joint name="obj/hinge" type="hinge" axis="0 1 0" range="0 1.5"/>'
        f'<geom name="obj/lid_geom" type="box" size="0.05 0.05 0.005" pos="0 0 0.005" '
        f'contype="{OBJECT_CONTYPE}" conaffinity="{OBJECT_CONAFFINITY}"/>'
        "</body></body>"
    )
)
"""A tiny articulated box: a fixed base with a hinged lid."""

NAMED_TYPES = (
    ("body", "nbody", mujoco.mjtObj.mjOBJ_BODY),
    ("joint", "njnt", mujoco.mjtObj.mjOBJ_JOINT),
    ("geom", "ngeom", mujoco.mjtObj.mjOBJ_GEOM),
    ("site", "nsite", mujoco.mjtObj.mjOBJ_SITE),
    ("actuator", "nu", mujoco.mjtObj.mjOBJ_ACTUATOR),
    ("tendon", "ntendon", mujoco.mjtObj.mjOBJ_TENDON),
    ("mesh", "nmesh", mujoco.mjtObj.mjOBJ_MESH),
    ("material", "nmat", mujoco.mjtObj.mjOBJ_MATERIAL),
    ("texture", "ntex", mujoco.mjtObj.mjOBJ_TEXTURE),
    ("sensor", "nsensor", mujoco.mjtObj.mjOBJ_SENSOR),
    ("light", "nlight", mujoco.mjtObj.mjOBJ_LIGHT),
)


@pytest.fixture(scope="module")
def standalone():
    return build_shadow_model()


@pytest.fixture(scope="module")
def scene():
    return build_shadow_scene([BOX])


def _id(model, obj, name):
    i = mujoco.mj_name2id(model, obj, name)
    assert i >= 0, name
    return i


def test_standalone_sizes_and_names(standalone):
    model, names = standalone
    assert model.nu == 26 and len(names.actuator_names) == 26
    assert model.njnt == 30 and model.nq == 30
    assert len(names.wrist_joint_names) == 6 and len(names.finger_joint_names) == 24
    assert len(names.keypoint_site_names) == 21
    assert names.actuator_names[:6] == tuple(f"shadow/A_{j[7:]}" for j in names.wrist_joint_names)
    for site in names.keypoint_site_names:
        _id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    assert [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(30)] == list(
        names.joint_names
    )
    # The forearm is gone: the wrapper's subtree is the whole hand.
    assert model.body_mass.sum() < 1.5


def test_every_element_named_and_prefixed(standalone, scene):
    for model, scene_names in (
        (standalone[0], {"key", "grid", "floor_mat", "sky"}),
        (scene[0], {"key", "grid", "floor_mat", "floor", "sky"}),
    ):
        for what, count, obj in NAMED_TYPES:
            for i in range(getattr(model, count)):
                if what == "body" and i == 0:
                    continue  # the world body
                name = mujoco.mj_id2name(model, obj, i)
                assert name, f"unnamed {what} #{i}"
                assert name.startswith(("shadow/", "obj/")) or name in scene_names, name


def test_custom_prefix_and_refusals():
    model, names = build_shadow_scene([BOX], prefix="rh/")
    assert names.palm_site == "rh/palm"
    _id(model, mujoco.mjtObj.mjOBJ_JOINT, "rh/FFJ3")
    with pytest.raises(InvalidArgumentError, match="prefix"):
        build_shadow_scene([], prefix="")
    clash = MjcfFragment(worldbody='<body name="shadow/palm"><geom size="0.01"/></body>')
    with pytest.raises(InvalidArgumentError, match="does not compile"):
        build_shadow_scene([clash])


def test_spec_is_editable():
    spec = build_shadow_spec()
    spec.body("shadow/palm").add_site(name="shadow/extra", pos=[0, 0, 0.01])
    model = spec.compile()
    _id(model, mujoco.mjtObj.mjOBJ_SITE, "shadow/extra")


def test_hand_geoms_collide_with_objects(scene):
    model, names = scene
    contact = dict(item.split("=", 1) for item in shlex.split(CONTACT_DEFAULTS))
    box = _id(model, mujoco.mjtObj.mjOBJ_GEOM, "obj/lid_geom")
    assert len(names.collision_geom_names) >= 16
    for g in names.collision_geom_names:
        gid = _id(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        assert (model.geom_contype[gid], model.geom_conaffinity[gid]) == (
            HAND_CONTYPE, HAND_CONAFFINITY)  # fmt: skip
        assert model.geom_contype[gid] & model.geom_conaffinity[box]
        assert model.geom_condim[gid] == int(contact["condim"])
        np.testing.assert_allclose(
            model.geom_friction[gid], [float(v) for v in contact["friction"].split()]
        )
        np.testing.assert_allclose(
            model.geom_solref[gid], [float(v) for v in contact["solref"].split()]
        )
    visual = [g for g in names.geom_names if g not in names.collision_geom_names]
    for g in visual:
        gid = _id(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        assert model.geom_contype[gid] == 0 and model.geom_conaffinity[gid] == 0
    bodies = {
        model.body_rootid[model.geom_bodyid[_id(model, mujoco.mjtObj.mjOBJ_GEOM, g)]]
        for g in names.geom_names
    }
    assert bodies == {_id(model, mujoco.mjtObj.mjOBJ_BODY, names.wrapper_body)}
    hand_bodies = [b for b in range(model.nbody) if model.body_rootid[b] == next(iter(bodies))]
    assert np.all(model.body_gravcomp[hand_bodies] == 1.0)


def test_wrist_joints_place_the_wrapper_exactly(standalone):
    model, names = standalone
    data = mujoco.MjData(model)
    wrapper = _id(model, mujoco.mjtObj.mjOBJ_BODY, names.wrapper_body)
    rng = np.random.default_rng(0)
    for _ in range(5):
        pos, ang = rng.uniform(-0.5, 0.5, 3), rng.uniform(-np.pi, np.pi, 3)
        data.qpos[:] = 0.0
        data.qpos[:6] = np.r_[pos, ang]
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.xpos[wrapper], pos, atol=1e-12)
        np.testing.assert_allclose(data.xmat[wrapper].reshape(3, 3), rotation_xyz(ang), atol=1e-12)
        # The wrist keypoint is the hinge pivot: it sits on the wrapper origin.
        wrist = _id(model, mujoco.mjtObj.mjOBJ_SITE, names.keypoint_site_names[0])
        np.testing.assert_allclose(data.site_xpos[wrist], pos, atol=1e-12)


def test_rest_pose_is_the_hand_frame(standalone):
    """At zero the hand lies palm down, fingers along +x, thumb toward +y (the MANO-like frame)."""
    model, names = standalone
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    kp = np.array(
        [data.site_xpos[_id(model, mujoco.mjtObj.mjOBJ_SITE, s)] for s in names.keypoint_site_names]
    )
    assert tuple(k for k, _, _ in KEYPOINT_BODIES) == KEYPOINT_NAMES
    assert KEYPOINT_SITES[0] == "kp_wrist"
    for chain in ((5, 6, 7, 8), (9, 10, 11, 12), (13, 14, 15, 16), (17, 18, 19, 20)):
        assert np.all(np.diff(kp[list(chain), 0]) > 0.015)  # along +x, joint after joint
    assert kp[5, 1] > kp[9, 1] > kp[13, 1] > kp[17, 1]  # index on the thumb side
    assert kp[4, 1] > 0.05 and kp[1, 2] < 0  # thumb toward +y, slightly palmar (-z)
    palm = _id(model, mujoco.mjtObj.mjOBJ_SITE, names.palm_site)
    np.testing.assert_allclose(data.site_xmat[palm].reshape(3, 3), np.eye(3), atol=1e-9)


def test_tendon_coupling_of_the_distal_joints(scene):
    model, names = scene
    assert len(names.coupling_tendon_names) == 4
    data = mujoco.MjData(model)
    for t in names.coupling_tendon_names:
        tid = _id(model, mujoco.mjtObj.mjOBJ_TENDON, t)
        assert model.tendon_num[tid] == 2 and model.tendon_limited[tid]
        np.testing.assert_allclose(model.tendon_range[tid], [-0.001, 0.001])
    # Drive the index's middle joint (FFJ1): the distal joint (FFJ0) follows through the tendon.
    act = {n: i for i, n in enumerate(names.actuator_names)}
    tz = model.jnt_qposadr[_id(model, mujoco.mjtObj.mjOBJ_JOINT, "shadow/wrist_tz")]
    data.qpos[tz] = data.ctrl[act["shadow/A_wrist_tz"]] = 0.3  # in the air, away from the box
    data.ctrl[act["shadow/A_FFJ1"]] = 1.2
    for _ in range(750):
        mujoco.mj_step(model, data)
    j1 = data.qpos[model.jnt_qposadr[_id(model, mujoco.mjtObj.mjOBJ_JOINT, "shadow/FFJ1")]]
    j0 = data.qpos[model.jnt_qposadr[_id(model, mujoco.mjtObj.mjOBJ_JOINT, "shadow/FFJ0")]]
    assert j1 > 0.8
    assert abs(0.00705 * j0 - 0.00805 * j1) < 0.0015  # within the tendon's range (+ softness)


def test_random_control_one_second_is_clean(scene):
    """Random finger targets over their whole range, the wrist jittering over the lid: the hand
    touches the object, MuJoCo raises no warning and the state stays finite."""
    model, names = scene
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    lo, hi = model.actuator_ctrlrange.T
    centre = np.where(model.actuator_ctrllimited, (lo + hi) / 2, 0.0)
    half = np.where(model.actuator_ctrllimited, (hi - lo) / 2, 0.0)
    act = {n: i for i, n in enumerate(names.actuator_names)}
    wrist = [act[f"shadow/A_{j[7:]}"] for j in names.wrist_joint_names]
    start = np.array([0.2, 0.0, 0.15, 0.0, 0.0, 0.0])  # palm down, fingers over the lid
    qadr = [
        model.jnt_qposadr[_id(model, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in names.wrist_joint_names
    ]
    data.qpos[qadr] = start
    obj = {_id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in ("obj/lid_geom", "obj/base_geom")}
    hand = {_id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in names.collision_geom_names}
    touched, deepest = 0, 0.0
    for step in range(500):  # 1 s at 2 ms
        if step % 50 == 0:  # new random targets every 0.1 s
            target = centre + half * rng.uniform(-1, 1, model.nu)
            target[wrist] = start + rng.uniform(-0.05, 0.05, 6)
        data.ctrl[:] = target
        mujoco.mj_step(model, data)
        pairs = {(int(c.geom1), int(c.geom2)) for c in data.contact[: data.ncon]}
        touched += any((a in hand and b in obj) or (b in hand and a in obj) for a, b in pairs)
        deepest = min([deepest, *(c.dist for c in data.contact[: data.ncon])])
    assert touched > 20  # the hand was in contact with the object for a while
    assert deepest > -0.01  # no blow-through, even with the wrist servo driven into the lid
    assert np.all(data.warning.number == 0), [w.number for w in data.warning]
    assert np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()
    assert np.abs(data.qvel).max() < 100.0


def test_wrist_servos_hold_the_hand_against_gravity(standalone):
    model, _ = standalone
    data = mujoco.MjData(model)
    target = np.array([0.1, -0.05, 0.3, 0.2, -0.3, 0.4])
    data.ctrl[:6] = target
    for _ in range(1000):
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(data.qpos[:3], target[:3], atol=2e-3)
    np.testing.assert_allclose(data.qpos[3:6], target[3:], atol=2e-2)


def test_model_files_come_from_the_installed_package_without_importing_it():
    code = (
        "import sys; from robots.shadow.model import build_shadow_model; "
        "from robots.shadow.assets import shadow_asset_paths; build_shadow_model(); "
        "p = shadow_asset_paths(); assert 'site-packages' in str(p.robot_xml) or "
        "'gymnasium_robotics' in str(p.robot_xml); "
        "assert 'gymnasium_robotics' not in sys.modules, 'imported gymnasium_robotics'"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
