"""Procedural articulated objects: registry, geometry, kinematics, SDF, point clouds, MJCF.

Fast tests use two instances per category and variant; the full sweep over every instance is
marked slow.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from haoi_envs.constants import CATEGORIES
from haoi_envs.errors import HaoiError, InvalidArgumentError, InvalidChoiceError
from haoi_envs.mjcf import compose_scene
from haoi_envs.objects import (
    GRASP_REGION_MARGIN,
    INSTANCES_PER_CATEGORY,
    ArticulatedObject,
    list_categories,
    make_object,
    variants,
)
from haoi_envs.objects.generators import GENERATORS
from haoi_envs.objects.generators.shapes import MIN_THICKNESS, min_thickness

CASES = [(c, v) for c in CATEGORIES for v in variants(c)]
CASE_IDS = [f"{c}-{v}" for c, v in CASES]
FAST_INSTANCES = (0, 1)
OPENING_DIRECTION = {
    "screen_front_edge": (0, 0, 1),
    "lid_front_edge": (0, 0, 1),
    "arm_front_end": (0, 0, 1),
    "blade_finger_ring": (0, 1, 0),
    "door_handle": (1, 0, 0),
    "drawer_handle": (1, 0, 0),
    "rack_front_bar": (1, 0, 0),
    "temple_left_tip": (-1, 0, 0),
    "temple_right_tip": (-1, 0, 0),
}
"""World direction in which opening moves each probe region's centre."""


def _set_q(model, data, obj: ArticulatedObject, q, prefix="obj/") -> None:
    for j, spec in enumerate(obj.joints):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, prefix + spec.name)
        data.qpos[model.jnt_qposadr[jid]] = q[j]


def _local(obj: ArticulatedObject, part: int, points: np.ndarray, q=None) -> np.ndarray:
    t = obj.part_pose(part, q)
    return (points - t[:3, 3]) @ t[:3, :3]


# ---------------------------------------------------------------------------- registry
def test_registry_lists_categories_variants_and_instance_count():
    assert list_categories() == CATEGORIES
    assert INSTANCES_PER_CATEGORY >= 30
    assert variants("cabinet") == ("door", "drawer")
    assert variants("dishwasher") == ("door", "rack")
    for c in ("laptop", "box", "stapler", "scissors", "eyeglasses"):
        assert variants(c) == ("default",)


def test_default_variant_follows_instance_parity():
    assert make_object("cabinet", 0).variant == "door"
    assert make_object("cabinet", 1).variant == "drawer"
    assert make_object("dishwasher", 2).joint_type == "revolute"
    assert make_object("dishwasher", 3).joint_type == "prismatic"
    assert make_object("cabinet", 1, variant="door").joint_type == "revolute"


def test_instances_are_deterministic_and_distinct():
    from haoi_envs.objects.registry import _build

    for c in CATEGORIES:
        a = make_object(c, 3)
        b = _build(c, 3, a.variant, None)  # bypasses the cache
        assert a.meta["params"] == b.meta["params"]
        np.testing.assert_array_equal(a.size_m, b.size_m)
        other = make_object(c, 4, variant=a.variant)
        assert a.meta["params"] != other.meta["params"]
        assert not np.allclose(a.size_m, other.size_m)
        assert a.name != other.name


def test_seed_makes_fresh_instances():
    a = make_object("laptop", instance=None, seed=123)
    b = make_object("laptop", seed=123)
    c = make_object("laptop", seed=124)
    assert a.instance is None and a.name == "laptop_s123"
    assert a.meta["params"] == b.meta["params"] != c.meta["params"]
    assert make_object("cabinet", seed=5, variant="door").variant == "door"
    assert make_object("cabinet", seed=5).variant == "drawer"  # odd seed


def test_make_object_is_cheap_and_cached():
    a = make_object("dishwasher", 5)
    assert a is make_object("dishwasher", 5)
    fresh = make_object("dishwasher", seed=77)
    assert fresh._part_meshes is None  # meshes are lazy


def test_registry_errors_list_valid_values():
    with pytest.raises(InvalidChoiceError, match="Did you mean 'laptop'"):
        make_object("labtop")
    with pytest.raises(InvalidChoiceError, match="instance"):
        make_object("laptop", INSTANCES_PER_CATEGORY)
    with pytest.raises(InvalidChoiceError, match="'door', 'drawer'"):
        make_object("cabinet", 0, variant="rack")
    with pytest.raises(InvalidArgumentError):
        make_object("laptop", instance=None)
    with pytest.raises(InvalidChoiceError):
        variants("sofa")
    obj = make_object("laptop", 0)
    with pytest.raises(InvalidChoiceError, match="'base', 'screen'"):
        obj.part_pose("lid")
    with pytest.raises(InvalidArgumentError):
        obj.part_poses(np.zeros(3))
    with pytest.raises(HaoiError):
        obj.sample_point_cloud(0)


# ---------------------------------------------------------------------------- per case
@pytest.mark.parametrize(("category", "variant"), CASES, ids=CASE_IDS)
def test_sizes_masses_and_thickness_within_documented_ranges(category, variant):
    gen = GENERATORS[category]
    lo, hi = (np.asarray(b) for b in gen.size_bounds_m)
    for i in range(4):
        obj = make_object(category, i, variant=variant)
        assert np.all(obj.size_m >= lo - 1e-9) and np.all(obj.size_m <= hi + 1e-9), obj.size_m
        assert gen.mass_range_kg[0] - 1e-9 <= obj.total_mass <= gen.mass_range_kg[1] + 1e-9
        b = obj.bounds()
        assert abs(b[0, 2]) < 1e-9  # stands on z = 0
        np.testing.assert_allclose(b[0, :2], -b[1, :2], atol=1e-9)  # centred footprint
        thin = min(min_thickness(p) for part in obj.parts for p in part.primitives)
        assert thin >= MIN_THICKNESS - 1e-9


@pytest.mark.parametrize(("category", "variant"), CASES, ids=CASE_IDS)
def test_joint_conventions_closed_at_zero_and_opening_with_q(category, variant):
    obj = make_object(category, 0, variant=variant)
    r = obj.joint_ranges
    assert r.shape == (obj.num_joints, 2)
    assert np.all(r[:, 0] == 0) and np.all(r[:, 1] > 0)
    assert obj.parts[0].parent is None
    assert {j.type for j in obj.joints} == {obj.joint_type}
    for j, spec in enumerate(obj.joints):
        q = np.zeros(obj.num_joints)
        q[j] = 0.15 * spec.range[1]
        # the probe region's centre moves the way opening moves it
        region = next(
            r for r in obj.grasp_regions if r.name in OPENING_DIRECTION and r.part == spec.part
        )
        k = obj.part_index(spec.part)
        c0, c1 = (
            obj.part_pose(k, x)[:3, :3] @ region.center + obj.part_pose(k, x)[:3, 3]
            for x in (None, q)
        )
        assert np.dot(c1 - c0, OPENING_DIRECTION[region.name]) > 0.005, spec.name
        assert np.linalg.norm(obj.joint_axis_world(j, q)) == pytest.approx(1.0)
        # the origin of a joint stays on its own axis as the joint moves
        o0, o1 = obj.joint_origin_world(j), obj.joint_origin_world(j, q)
        if spec.type == "revolute":
            np.testing.assert_allclose(o0, o1, atol=1e-12)
        else:
            np.testing.assert_allclose(o1 - o0, q[j] * obj.joint_axis_world(j), atol=1e-12)
        assert spec.frictionloss > 0 and spec.damping > 0
    moving = {j.part for j in obj.joints}
    assert moving <= {r.part for r in obj.grasp_regions}  # a region on every movable part


@pytest.mark.parametrize(("category", "variant"), CASES, ids=CASE_IDS)
def test_part_meshes_are_watertight_with_positive_volume(category, variant):
    for i in FAST_INSTANCES:
        obj = make_object(category, i, variant=variant)
        meshes = obj.part_meshes()
        assert len(meshes) == obj.num_parts
        for m in meshes:
            assert m.is_watertight and m.volume > 0
        q = obj.joint_ranges[:, 1] * 0.5
        placed = obj.meshes(q)
        for k, m in enumerate(placed):
            t = obj.part_pose(k, q)
            np.testing.assert_allclose(m.vertices, meshes[k].vertices @ t[:3, :3].T + t[:3, 3])
        assert len(obj.mesh(q).faces) == sum(len(m.faces) for m in meshes)
        mp = obj.mass_properties()
        for p in mp:
            assert p.mass > 0 and np.all(np.linalg.eigvalsh(p.inertia) > 0)
        com0, com1 = obj.center_of_mass(), obj.center_of_mass(q)
        assert com0.shape == (3,) and not np.allclose(com0, com1)


@pytest.mark.parametrize(("category", "variant"), CASES, ids=CASE_IDS)
def test_point_cloud_shapes_normals_labels_and_joint_state(category, variant):
    obj = make_object(category, 1, variant=variant)
    n = 8192
    pc = obj.sample_point_cloud(n, seed=3)
    assert pc.points.shape == (n, 3) and pc.normals.shape == (n, 3) and len(pc) == n
    assert pc.part_id.shape == (n,) and pc.graspable.dtype == bool
    np.testing.assert_allclose(np.linalg.norm(pc.normals, axis=1), 1.0, atol=1e-9)
    assert set(np.unique(pc.part_id)) == set(range(obj.num_parts))
    # every movable part has graspable points, and they lie on its (inflated) regions
    names = obj.part_names
    for spec in obj.joints:
        k = names.index(spec.part)
        assert pc.graspable[pc.part_id == k].any(), spec.part
    for k in range(obj.num_parts):
        sel = pc.graspable & (pc.part_id == k)
        local = _local(obj, k, pc.points[sel])
        inside = np.zeros(len(local), bool)
        for r in obj.grasp_regions:
            if r.part == names[k]:
                inside |= r.contains(local, GRASP_REGION_MARGIN)
        assert inside.all()
    # normals point outward of their own part
    for k in range(obj.num_parts):
        sel = pc.part_id == k
        d = obj.part_signed_distances(pc.points[sel] + 1e-3 * pc.normals[sel])[k]
        assert np.mean(d > 0) > 0.98  # all but points in concave creases between primitives
    # at a joint state, the cloud is the closed cloud moved by the part poses
    q = 0.7 * obj.joint_ranges[:, 1]
    pq = obj.sample_point_cloud(n, q=q, seed=3)
    rel = np.linalg.inv(obj.part_poses()) @ obj.part_poses(q)  # closed -> q, per part
    for k in range(obj.num_parts):
        sel = pc.part_id == k
        t = obj.part_poses(q)[k] @ np.linalg.inv(obj.part_poses()[k])
        np.testing.assert_allclose(
            pq.points[sel], pc.points[sel] @ t[:3, :3].T + t[:3, 3], atol=1e-12
        )
        np.testing.assert_allclose(pq.normals[sel], pc.normals[sel] @ t[:3, :3].T, atol=1e-12)
    assert rel.shape == (obj.num_parts, 4, 4)
    np.testing.assert_array_equal(pq.graspable, pc.graspable)
    other = obj.sample_point_cloud(n, seed=4)
    assert not np.allclose(other.points, pc.points)


@pytest.mark.parametrize(("category", "variant"), CASES, ids=CASE_IDS)
def test_signed_distance_sign_and_agreement_with_mesh_contains(category, variant):
    obj = make_object(category, 0, variant=variant)
    q = 0.5 * obj.joint_ranges[:, 1]
    rng = np.random.default_rng(0)
    b = obj.bounds(q)
    pts = rng.uniform(b[0] - 0.01, b[1] + 0.01, (3000, 3))
    sd = obj.signed_distance(pts, q)
    inside = np.zeros(len(pts), bool)
    for m in obj.meshes(q):
        inside |= m.contains(pts)
    clear = np.abs(sd) > 2e-4  # polygonised cylinders differ from the analytic ones by < 0.1 mm
    np.testing.assert_array_equal(sd[clear] < 0, inside[clear])
    assert inside.any()
    far = np.array([[b[1, 0] + 1.0, 0.0, 0.3], [0.0, b[0, 1] - 0.5, 0.05], [0.1, 0.2, 2.0]])
    mesh = obj.mesh(q)
    _, exact, _ = mesh.nearest.on_surface(far)
    np.testing.assert_allclose(obj.signed_distance(far, q), exact, atol=2e-4)
    pc = obj.sample_point_cloud(512, q=q)
    for k in range(obj.num_parts):
        sel = pc.part_id == k
        d_in = obj.part_signed_distances(pc.points[sel] - 1e-3 * pc.normals[sel], q)[k]
        assert np.all(d_in < 0)
    near = obj.nearest_part(pc.points + 1e-4 * pc.normals, q)
    assert np.mean(near == pc.part_id) > 0.9
    # torch agrees with numpy and is differentiable
    tp = torch.tensor(pts, dtype=torch.float64, requires_grad=True)
    poses = torch.as_tensor(obj.part_poses(q))
    st = obj.signed_distance_torch(tp, poses)
    np.testing.assert_allclose(st.detach().numpy(), sd, atol=1e-9)
    st.sum().backward()
    g = tp.grad.numpy()
    assert np.all(np.isfinite(g))
    outside = sd > 1e-3
    np.testing.assert_allclose(np.linalg.norm(g[outside], axis=1), 1.0, atol=1e-6)


def test_signed_distance_torch_batches_and_follows_joint_state():
    obj = make_object("laptop", 2)
    qs = torch.tensor([[0.0], [1.0], [2.0]], dtype=torch.float64, requires_grad=True)
    poses = obj.part_poses_torch(qs)  # (3, P, 4, 4)
    np.testing.assert_allclose(poses.detach().numpy(), obj.part_poses(qs.detach().numpy()))
    pc = obj.sample_point_cloud(64, q=[1.0])
    pts = torch.as_tensor(pc.points).expand(3, -1, -1)
    d = obj.signed_distance_torch(pts, poses)
    assert d.shape == (3, 64)
    assert torch.allclose(d[1], torch.zeros(64, dtype=torch.float64), atol=1e-9)
    assert (d[0].abs() > 1e-3).any() and (d[2].abs() > 1e-3).any()
    d.abs().sum().backward()  # differentiable in the joint state through the poses
    assert torch.isfinite(qs.grad).all() and qs.grad.abs().sum() > 0
    f32 = obj.signed_distance_torch(pts.float(), poses.detach().float())
    assert f32.dtype == torch.float32


@pytest.mark.parametrize(("category", "variant"), CASES, ids=CASE_IDS)
def test_mjcf_compiles_and_body_poses_match_part_poses(category, variant):
    obj = make_object(category, 1, variant=variant)
    frag = obj.to_mjcf(prefix="o/")
    model = mujoco.MjModel.from_xml_string(compose_scene([frag]))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    for q in (np.zeros(obj.num_joints), rng.uniform(0, 1, obj.num_joints) * obj.joint_ranges[:, 1]):
        _set_q(model, data, obj, q, "o/")
        mujoco.mj_forward(model, data)
        for k, p in enumerate(obj.parts):
            bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "o/" + p.name)
            t = obj.part_pose(k, q)
            np.testing.assert_allclose(data.xpos[bid], t[:3, 3], atol=1e-6)
            np.testing.assert_allclose(data.xmat[bid].reshape(3, 3), t[:3, :3], atol=1e-6)
    for r in obj.grasp_regions:
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"o/grasp_{r.name}")
        assert sid >= 0
        k = obj.part_index(r.part)
        t = obj.part_pose(k, q)
        np.testing.assert_allclose(
            data.site_xmat[sid].reshape(3, 3)[:, 2], t[:3, :3] @ r.approach, atol=1e-6
        )
    for spec in obj.joints:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "o/" + spec.name)
        np.testing.assert_allclose(model.jnt_range[jid], spec.range)
        assert model.dof_frictionloss[model.jnt_dofadr[jid]] == pytest.approx(spec.frictionloss)
    # the object collides with the hand class only
    gid = np.flatnonzero(model.geom_bodyid > 0)
    assert np.all(model.geom_contype[gid] == 0) and np.all(model.geom_conaffinity[gid] == 1)
    assert np.all(model.geom_condim[gid] == 4)
    mass = sum(model.body_mass[1:])
    assert mass == pytest.approx(obj.total_mass, rel=1e-6)


@pytest.mark.parametrize(("category", "variant"), CASES, ids=CASE_IDS)
def test_passive_simulation_from_an_open_state_is_stable(category, variant):
    obj = make_object(category, 0, variant=variant)
    model = mujoco.MjModel.from_xml_string(compose_scene([obj.to_mjcf()]))
    data = mujoco.MjData(model)
    q = 0.6 * obj.joint_ranges[:, 1]
    _set_q(model, data, obj, q)
    mujoco.mj_forward(model, data)
    q0 = data.qpos.copy()
    for _ in range(int(1.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning)
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    limit = np.radians(3.0) if obj.joint_type == "revolute" else 0.01
    assert np.max(np.abs(data.qpos - q0)) < limit  # frictionloss holds the part where left


def test_lids_have_a_lip_and_handles_stand_off():
    laptop = make_object("laptop", 0)
    screen = laptop.meshes()[1].bounds
    base = laptop.meshes()[0].bounds
    assert screen[1, 0] - base[1, 0] >= 0.004  # the screen overhangs the base front
    box = make_object("box", 0)
    lid, body = box.meshes()[1].bounds, box.meshes()[0].bounds
    assert lid[1, 0] - body[1, 0] >= 0.008
    for c, v, region, front_part in (
        ("cabinet", "door", "door_handle", "door"),
        ("cabinet", "drawer", "drawer_handle", "drawer"),
        ("dishwasher", "door", "door_handle", "door"),
    ):
        obj = make_object(c, 0, variant=v)
        r = next(g for g in obj.grasp_regions if g.name == region)
        k = obj.part_index(front_part)
        panel = obj.parts[k].primitives[0]
        face = panel.pos[0] + panel.size[0]  # front face of the door or drawer front, part x
        assert 0.025 <= r.center[0] - face <= 0.035


def test_describe_reports_joints_masses_and_regions():
    obj = make_object("eyeglasses", 0)
    d = obj.describe()
    assert d["category"] == "eyeglasses" and d["instance"] == 0 and d["joint_type"] == "revolute"
    assert [j["name"] for j in d["joints"]] == ["temple_left_hinge", "temple_right_hinge"]
    assert d["mass_kg"] == pytest.approx(sum(d["masses"].values()), abs=1e-3)
    assert {r["label"] for r in d["grasp_regions"]} == {"middle", "tip"}
    np.testing.assert_allclose(d["joints"][0]["axis"], [0, 0, -1], atol=1e-6)
    assert {p["noun"] for p in d["parts"]} == {"frame", "temple"}


# ---------------------------------------------------------------------------- slow sweep
@pytest.mark.slow
@pytest.mark.parametrize(("category", "variant"), CASES, ids=CASE_IDS)
def test_every_instance_is_distinct_valid_and_compiles(category, variant):
    gen = GENERATORS[category]
    lo, hi = (np.asarray(b) for b in gen.size_bounds_m)
    sizes = []
    for i in range(INSTANCES_PER_CATEGORY):
        obj = make_object(category, i, variant=variant)
        sizes.append(obj.size_m)
        assert np.all(obj.size_m >= lo - 1e-9) and np.all(obj.size_m <= hi + 1e-9)
        assert gen.mass_range_kg[0] - 1e-9 <= obj.total_mass <= gen.mass_range_kg[1] + 1e-9
        assert all(m.is_watertight and m.volume > 0 for m in obj.part_meshes())
        pc = obj.sample_point_cloud(8192)
        for spec in obj.joints:
            assert pc.graspable[pc.part_id == obj.part_index(spec.part)].any()
        mujoco.MjModel.from_xml_string(compose_scene([obj.to_mjcf()]))
    sizes = np.round(np.array(sizes), 6)
    assert len(np.unique(sizes, axis=0)) == INSTANCES_PER_CATEGORY
