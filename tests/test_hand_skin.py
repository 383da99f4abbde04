"""The hand's 778-vertex skin in MuJoCo: the template mesh, deformed like the torch model's.

"The capsule hand" is ``build_hand_fragment(skin=False)``, the hand as it was before the skin.

Tolerances: at a pose the MJCF joints represent exactly (any ``hinges_to_pose`` pose, with any
wrist) the MJCF bodies' world poses equal the torch model's joint transforms up to float64
rounding, and MuJoCo's skin is then the torch model's linear blend skinning with the same weights,
evaluated in float32: vertices, bind poses and the blended result are float32, whose relative
precision 6e-8 over coordinates below 1 m gives errors under 1e-6 m (measured: 2e-8 m at rest,
1e-7 m posed). The bounds, 1e-6 m at rest and 1e-5 m posed, keep a margin and are still 100 times
below the millimetre that matters in a render. (At a 45-d MANO pose off the hinges the MJCF hand
shows the pose's projection onto the hinges, :func:`~haoi_envs.hand.hinges.pose_to_hinges`: that
is a gap of the joints, not of the skin, and is not tested here.)
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from haoi_envs.envs.mano_embodiment import ManoEmbodiment
from haoi_envs.hand import (
    HINGE_LIMITS,
    HandMjcf,
    ManoLikeHand,
    build_hand_fragment,
    hinges_to_pose,
    mesh_template,
    params_to_qpos,
)
from haoi_envs.hand import skin as hand_skin
from haoi_envs.mjcf import COLLISION_GEOM_GROUP, MjcfFragment, SceneOptions, compose_scene
from haoi_envs.render import SceneRenderer, look_at_camera

SHAPE = np.array([0.8, -0.5, 1.2, 0.3, -1.0, 0.6, -0.4, 0.9, -1.3, 0.7])
REST_TOL = 1e-6
"""Skin vs template at the rest pose, metres (float32 storage)."""
POSED_TOL = 1e-5
"""Skin vs torch model at hinge poses, metres (float32 blending)."""


def _compile(**kwargs) -> tuple[HandMjcf, mujoco.MjModel]:
    hand = build_hand_fragment(**kwargs)
    model = mujoco.MjModel.from_xml_string(
        compose_scene([hand.fragment], SceneOptions(offwidth=96, offheight=96))
    )
    return hand, model


@pytest.fixture(scope="module")
def skinned():
    return _compile(shape=SHAPE)


@pytest.fixture(scope="module")
def torch_hand() -> ManoLikeHand:
    return ManoLikeHand(dtype=torch.float64)


def _skin_vertices(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """(778, 3) the skin vertices MuJoCo computes for rendering (``mjv_updateScene``)."""
    scene = mujoco.MjvScene(model, maxgeom=100)
    mujoco.mjv_updateScene(model, data, mujoco.MjvOption(), None, mujoco.MjvCamera(),
                           mujoco.mjtCatBit.mjCAT_ALL, scene)  # fmt: skip
    assert scene.nskin == 1
    n = int(scene.skinvertnum[0])
    return scene.skinvert[: 3 * n].reshape(n, 3).astype(np.float64)


def _hand_qpos_adr(model: mujoco.MjModel, hand) -> np.ndarray:
    names = (*hand.wrist_joint_names, *hand.finger_joint_names)
    return np.array([model.joint(n).qposadr[0] for n in names])


def test_skin_is_the_template_mesh(skinned):
    hand, model = skinned
    assert hand.skin_name == "hand/skin" and model.nskin == 1
    skin = model.skin(hand.skin_name)
    assert skin.vertnum[0] == 778 == mesh_template.NUM_PALM_VERTICES + 15 * 42
    assert skin.facenum[0] == len(mesh_template.FACES) == 1492
    np.testing.assert_array_equal(model.skin_face.reshape(-1, 3), mesh_template.FACES)
    assert model.skin_group[0] == hand_skin.SKIN_GROUP
    assert np.allclose(model.skin_rgba[0], hand_skin.SKIN_RGBA)
    # 16 bones, one per hand body, weights as the template's (each vertex's summing to 1).
    assert model.skin_bonenum[0] == 16
    bodies = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in model.skin_bonebodyid]
    assert tuple(bodies) == hand_skin.bone_body_names() and set(bodies) == set(hand.body_names)
    weights = np.zeros((778, 16))
    for b in range(16):
        adr, num = model.skin_bonevertadr[b], model.skin_bonevertnum[b]
        weights[model.skin_bonevertid[adr : adr + num], b] = model.skin_bonevertweight[
            adr : adr + num
        ]
    np.testing.assert_allclose(weights, mesh_template.dense_weights(), atol=1e-7)
    np.testing.assert_allclose(weights.sum(1), 1.0, atol=1e-6)


def test_bind_pose_reproduces_the_template_at_rest(torch_hand):
    hand, model = _compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert np.abs(_skin_vertices(model, data) - mesh_template.REST_VERTICES).max() < REST_TOL
    hand, model = _compile(shape=SHAPE)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rest = torch_hand(np.zeros(3), np.zeros(45), np.zeros(3), SHAPE).vertices.numpy()
    assert np.abs(_skin_vertices(model, data) - rest).max() < REST_TOL


def test_posed_vertices_follow_the_bodies(skinned, torch_hand):
    hand, model = skinned
    data = mujoco.MjData(model)
    adr = _hand_qpos_adr(model, hand)
    bodies = [model.body(n).id for n in hand_skin.bone_body_names()]
    skin = hand_skin.hand_skin(SHAPE)
    rng = np.random.default_rng(0)
    lo, hi = HINGE_LIMITS.T
    for _ in range(8):
        angles = lo + (hi - lo) * rng.random(21)
        rot, trans = rng.normal(size=3), rng.uniform(-0.5, 0.5, size=3)
        pose = hinges_to_pose(angles)
        data.qpos[adr] = params_to_qpos(rot, trans, pose)
        mujoco.mj_forward(model, data)
        got = _skin_vertices(model, data)
        want = torch_hand(rot, pose, trans, SHAPE).vertices.numpy()
        assert np.linalg.norm(got - want, axis=1).max() < POSED_TOL
        lbs = hand_skin.blend_vertices(skin, data.xpos[bodies], data.xmat[bodies])
        assert np.linalg.norm(got - lbs, axis=1).max() < POSED_TOL
        assert np.abs(got - mesh_template.REST_VERTICES).max() > 0.05  # it did move


def test_skin_follows_a_mounted_hand(torch_hand):
    from haoi_envs.data.mounted_hand import MountedManoEmbodiment, mount_rotation

    mount = mount_rotation(np.array([0.3, -0.5, 0.8]))
    model, names = MountedManoEmbodiment(mount).build(MjcfFragment())
    data = mujoco.MjData(model)
    adr = np.array([model.joint(n).qposadr[0] for n in names.wrist_joint_names
                    + names.finger_joint_names])  # fmt: skip
    lo, hi = HINGE_LIMITS.T
    angles = lo + (hi - lo) * np.random.default_rng(1).random(21)
    rot, trans = np.array([0.4, -0.2, 1.1]), np.array([0.1, 0.2, 0.3])
    data.qpos[adr] = params_to_qpos(rot, trans, hinges_to_pose(angles))
    mujoco.mj_forward(model, data)
    want = torch_hand(rot, hinges_to_pose(angles), trans).vertices.numpy() @ mount.T
    assert np.linalg.norm(_skin_vertices(model, data) - want, axis=1).max() < POSED_TOL


def test_collision_geoms_and_physics_are_unchanged(skinned):
    hand, model = skinned
    _, bare = _compile(shape=SHAPE, skin=False)
    _, debug = _compile(shape=SHAPE, show_collision=True)
    assert bare.nskin == 0 and debug.nskin == 1
    assert model.ngeom == bare.ngeom == debug.ngeom == len(hand.geom_names) + 1 == 20  # + floor
    for m in (model, debug):
        for field in ("geom_type", "geom_size", "geom_pos", "geom_quat", "geom_contype",
                      "geom_conaffinity", "geom_condim", "geom_friction", "geom_solref",
                      "geom_solimp", "geom_margin", "geom_bodyid", "geom_rgba", "body_mass",
                      "body_inertia", "body_pos", "body_quat", "dof_damping", "dof_armature",
                      "actuator_gainprm"):  # fmt: skip
            np.testing.assert_array_equal(getattr(m, field), getattr(bare, field), err_msg=field)
    hand_geoms = [model.geom(n).id for n in hand.geom_names]
    assert np.all(model.geom_group[hand_geoms] == COLLISION_GEOM_GROUP)
    assert np.all(bare.geom_group[hand_geoms] == 0) and np.all(debug.geom_group[hand_geoms] == 0)
    assert debug.skin_rgba[0, 3] == pytest.approx(hand_skin.SKIN_DEBUG_ALPHA)
    # The same controls give bit-identical trajectories.
    rng = np.random.default_rng(2)
    lo, hi = bare.actuator_ctrlrange.T
    controls = lo + (hi - lo) * rng.random((3, bare.nu))
    finals = []
    for m in (model, bare):
        d = mujoco.MjData(m)
        d.qpos[_hand_qpos_adr(m, hand)[2]] = 0.05
        for step in range(150):
            d.ctrl[:] = controls[step // 50]
            mujoco.mj_step(m, d)
        finals.append(d.qpos.copy())
    np.testing.assert_array_equal(finals[0], finals[1])


def _render(model: mujoco.MjModel, hand, **renderer_kwargs) -> tuple[np.ndarray, np.ndarray]:
    """(64, 64, 3) image and (64, 64) segmentation object types of the hand at a bent pose."""
    data = mujoco.MjData(model)
    lo, hi = HINGE_LIMITS.T
    wrist = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])  # 10 cm above the floor, palm down
    data.qpos[_hand_qpos_adr(model, hand)] = np.concatenate([wrist, lo + 0.4 * (hi - lo)])
    mujoco.mj_forward(model, data)
    kp = data.site_xpos[[model.site(n).id for n in hand.site_names]]
    cam = look_at_camera(np.stack([kp.min(0), kp.max(0)]), zoom=1.1)
    r = SceneRenderer(model, 64, 64, **renderer_kwargs)
    try:
        image = r.render(data, cam)
        r._renderer.enable_segmentation_rendering()  # same scene and options, ids per pixel
        seg = r.render(data, cam)[..., 1]
    finally:
        r.close()
    return image, seg


def test_renders_show_the_skin_not_the_capsules(skinned):
    hand, model = skinned
    _, bare = _compile(shape=SHAPE, skin=False)
    skin_img, skin_seg = _render(model, hand)
    caps_img, caps_seg = _render(bare, hand)
    skin_px = skin_seg == mujoco.mjtObj.mjOBJ_SKIN
    assert skin_px.mean() > 0.1 and not (caps_seg == mujoco.mjtObj.mjOBJ_SKIN).any()
    # Skin pixels are skin-coloured: light, red > green > blue.
    rgb = np.median(skin_img[skin_px].astype(np.float64), axis=0)
    assert rgb[0] > 150 and rgb[0] > rgb[1] + 10 > rgb[2] + 20, rgb
    assert np.abs(skin_img.astype(int) - caps_img.astype(int)).mean() > 3.0
    # Only the floor is a geom in the skinned render; the capsule render shows the hand's too.
    geom = mujoco.mjtObj.mjOBJ_GEOM
    assert (caps_seg == geom).sum() > (skin_seg == geom).sum() + skin_px.sum() // 2
    # Debugging: the renderer's show_collision draws the capsules as the bare hand's, no skin.
    debug_img, debug_seg = _render(model, hand, show_collision=True)
    assert not (debug_seg == mujoco.mjtObj.mjOBJ_SKIN).any()
    np.testing.assert_array_equal(debug_img, caps_img)


def test_embodiment_option_shows_the_collision_geoms():
    for flag, group in ((False, COLLISION_GEOM_GROUP), (True, 0)):
        model, _ = ManoEmbodiment(shape=SHAPE, show_collision=flag).build(MjcfFragment())
        assert model.nskin == 1
        hand_geoms = [i for i in range(model.ngeom) if model.geom(i).name.startswith("hand/")]
        assert len(hand_geoms) == 19 and np.all(model.geom_group[hand_geoms] == group)
