"""URDF (PartNet-Mobility layout) and MJCF import of articulated objects, on tiny files."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch
import trimesh

from haoi_envs.errors import HaoiError, InvalidArgumentError, InvalidChoiceError
from haoi_envs.mjcf import compose_scene
from haoi_envs.objects import load_mjcf, load_object, load_urdf
from haoi_envs.objects.primitive_mesh import primitive_mesh

URDF = """<?xml version="1.0"?>
<robot name="tiny_cabinet">
  <link name="base"/>
  <link name="link_body">
    <visual><geometry><mesh filename="textured_objs/body.obj"/></geometry></visual>
    <collision><geometry><mesh filename="textured_objs/body.obj"/></geometry></collision>
  </link>
  <link name="link_door">
    <collision><geometry><mesh filename="textured_objs/door.obj"/></geometry></collision>
  </link>
  <link name="handle">
    <collision><origin xyz="0.03 -0.4 0.1"/>
      <geometry><box size="0.02 0.02 0.12"/></geometry></collision>
  </link>
  <link name="link_drawer">
    <inertial><mass value="1.5"/></inertial>
    <collision><geometry><box size="0.3 0.4 0.1"/></geometry></collision>
  </link>
  <joint name="door_joint" type="revolute">
    <origin xyz="0.2 0.23 0"/><axis xyz="0 0 -1"/>
    <parent link="link_body"/><child link="link_door"/>
    <limit lower="-1.9" upper="0"/>
  </joint>
  <joint name="handle_fixed" type="fixed"><parent link="link_door"/><child link="handle"/></joint>
  <joint name="drawer_joint" type="prismatic">
    <origin xyz="0.05 0 -0.22"/><axis xyz="1 0 0"/>
    <parent link="link_body"/><child link="link_drawer"/>
    <limit lower="0" upper="0.3"/><dynamics damping="3.0" friction="2.5"/>
  </joint>
  <joint name="body_fixed" type="fixed">
    <origin xyz="0 0 0.3" rpy="0 0 0"/><parent link="base"/><child link="link_body"/>
  </joint>
</robot>
"""

MJCF = """<mujoco model="tiny">
  <compiler angle="radian" meshdir="meshes"/>
  <asset><mesh name="door" file="door.obj"/></asset>
  <default><geom contype="1" conaffinity="1"/></default>
  <worldbody>
    <geom type="plane" size="1 1 0.1"/>
    <body name="frame" pos="0 0 0.3">
      <geom type="box" size="0.2 0.25 0.3"/>
      <body name="door" pos="0.2 0.23 0">
        <joint name="hinge" type="hinge" axis="0 0 1" range="-1.5 0" damping="0.2"/>
        <geom type="mesh" mesh="door"/>
        <body name="knob" pos="0.04 -0.4 0">
          <geom type="capsule" fromto="0 0 -0.05 0 0 0.05" size="0.01"/>
        </body>
      </body>
      <body name="drawer" pos="0 0 -0.2">
        <joint name="slide" type="slide" axis="1 0 0" range="0 0.3"/>
        <geom type="box" size="0.18 0.2 0.05"/>
        <geom type="sphere" size="0.02" pos="0.2 0 0" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _door_mesh() -> trimesh.Trimesh:
    door = trimesh.creation.box(extents=[0.02, 0.46, 0.56])
    door.apply_translation([0.01, -0.23, 0.0])  # hinge at the mesh origin, door toward -y
    return door


@pytest.fixture
def urdf_path(tmp_path):
    d = tmp_path / "textured_objs"
    d.mkdir()
    trimesh.creation.box(extents=[0.4, 0.5, 0.6]).export(d / "body.obj")
    _door_mesh().export(d / "door.obj")
    path = tmp_path / "mobility.urdf"
    path.write_text(URDF)
    return path


@pytest.fixture
def mjcf_path(tmp_path):
    d = tmp_path / "meshes"
    d.mkdir()
    _door_mesh().export(d / "door.obj")
    path = tmp_path / "tiny.xml"
    path.write_text(MJCF)
    return path


def _check_mjcf_poses(obj, q):
    model = mujoco.MjModel.from_xml_string(compose_scene([obj.to_mjcf(prefix="imp/")]))
    data = mujoco.MjData(model)
    for j, spec in enumerate(obj.joints):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "imp/" + spec.name)
        data.qpos[model.jnt_qposadr[jid]] = q[j]
    mujoco.mj_forward(model, data)
    for k, p in enumerate(obj.parts):
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "imp/" + p.name)
        t = obj.part_pose(k, q)
        np.testing.assert_allclose(data.xpos[bid], t[:3, 3], atol=1e-6)
        np.testing.assert_allclose(data.xmat[bid].reshape(3, 3), t[:3, :3], atol=1e-6)
    for _ in range(100):
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning) and np.all(np.isfinite(data.qpos))
    return model


def test_urdf_parts_merge_fixed_links_and_map_ranges(urdf_path):
    obj = load_urdf(urdf_path, ["handle"])
    assert obj.category == "custom" and obj.instance is None and obj.name == "tiny_cabinet"
    assert obj.part_names == ["base", "link_door", "link_drawer"]  # base+body, door+handle
    assert [j.name for j in obj.joints] == ["door_joint", "drawer_joint"]
    assert obj.joint_type == "mixed"
    np.testing.assert_allclose(obj.joint_ranges, [[0.0, 1.9], [0.0, 0.3]])
    # the door's closed state is its upper limit (0), so the axis flips: q = -theta
    np.testing.assert_allclose(obj.joints[0].axis, [0, 0, 1])
    assert obj.meta["joint_map"] == {"door_joint": (0.0, -1.0), "drawer_joint": (0.0, 1.0)}
    assert obj.joints[1].damping == 3.0 and obj.joints[1].frictionloss == 2.5
    assert obj.parts[2].mass == 1.5
    # recentred: body (0.4 deep) + door (2 cm) + handle (2 cm) stand on z = 0 around the origin
    np.testing.assert_allclose(obj.size_m, [0.44, 0.5, 0.6], atol=1e-9)
    np.testing.assert_allclose(obj.bounds()[0], [-0.22, -0.25, 0.0], atol=1e-9)
    # door hinge at the body's front right edge, at mid height; q opens the door toward +x
    np.testing.assert_allclose(obj.joint_origin_world(0), [0.18, 0.23, 0.3], atol=1e-9)
    handle0 = obj.part_pose(1)[:3, 3] + obj.part_pose(1)[:3, :3] @ [0.03, -0.4, 0.1]
    np.testing.assert_allclose(handle0, [0.21, -0.17, 0.4], atol=1e-9)
    t = obj.part_pose(1, [np.pi / 2, 0.0])
    handle = t[:3, 3] + t[:3, :3] @ [0.03, -0.4, 0.1]
    np.testing.assert_allclose(handle, [0.18 + 0.4, 0.23 + 0.03, 0.4], atol=1e-9)
    np.testing.assert_allclose(
        obj.part_pose(2, [0.0, 0.2])[:3, 3] - obj.part_pose(2)[:3, 3], [0.2, 0, 0], atol=1e-12
    )


def test_urdf_grasp_region_is_the_link_box_facing_out(urdf_path):
    obj = load_urdf(urdf_path, {"handle": "handle", "link_drawer": "front"})
    h = next(r for r in obj.grasp_regions if r.name == "handle")
    assert h.part == "link_door" and h.label == "handle"
    t = obj.part_pose("link_door")
    np.testing.assert_allclose(t[:3, :3] @ h.center + t[:3, 3], [0.21, -0.17, 0.4], atol=1e-9)
    np.testing.assert_allclose(sorted(h.half_extents), [0.01, 0.01, 0.06], atol=1e-9)
    np.testing.assert_allclose(t[:3, :3] @ h.approach, [1, 0, 0], atol=1e-9)
    pc = obj.sample_point_cloud(4096, q=[0.5, 0.1])
    assert pc.graspable[pc.part_id == 1].any() and pc.graspable[pc.part_id == 2].any()
    assert not pc.graspable[pc.part_id == 0].any()


def test_urdf_geometry_sdf_point_cloud_and_mjcf(urdf_path):
    obj = load_urdf(urdf_path, ["handle"])
    assert all(m.is_watertight and m.volume > 0 for m in obj.part_meshes())
    assert obj.parts[0].primitives[0].kind == "mesh"
    assert obj.parts[0].primitives[0].mesh_file.endswith("textured_objs/body.obj")
    q = np.array([0.8, 0.15])
    sd = obj.signed_distance([[-0.02, 0.0, 0.3], [0.0, 0.0, 2.0], [0.5, -0.5, 0.3]], q)
    assert sd[0] == pytest.approx(-0.2, abs=1e-6)  # the body's centre, 0.2 m from its sides
    assert sd[1] == pytest.approx(1.4, abs=1e-6)
    assert sd[2] > 0
    rng = np.random.default_rng(0)
    b = obj.bounds(q)
    pts = rng.uniform(b[0], b[1], (2000, 3))
    inside = np.zeros(len(pts), bool)
    for m in obj.meshes(q):
        inside |= m.contains(pts)
    sdn = obj.signed_distance(pts, q)
    clear = np.abs(sdn) > 1e-4
    np.testing.assert_array_equal(sdn[clear] < 0, inside[clear])
    # torch: mesh parts use the SDF grid (close to exact), differentiable in the points
    tp = torch.tensor(pts, requires_grad=True)
    st = obj.signed_distance_torch(tp, torch.as_tensor(obj.part_poses(q)))
    err = np.abs(st.detach().numpy() - sdn)
    assert err.mean() < 1e-3 and err.max() < 0.015  # about half a grid cell at worst
    assert np.mean((st.detach().numpy() < 0) == (sdn < 0)) > 0.98
    st.sum().backward()
    assert torch.isfinite(tp.grad).all()
    pc = obj.sample_point_cloud(1024, q=q)
    assert pc.points.shape == (1024, 3)
    own = obj.part_signed_distances(pc.points, q)[pc.part_id, np.arange(len(pc))]
    assert np.abs(own).max() < 1e-6  # on the surface of its own part
    model = _check_mjcf_poses(obj, q)
    assert model.nmesh == 2  # body and door meshes as file assets


def test_urdf_overrides_continuous_and_errors(urdf_path, tmp_path):
    obj = load_urdf(urdf_path, [], joint_range_override={"door_joint": (0.0, 1.2)})
    np.testing.assert_allclose(obj.joint_ranges[0], [0.0, 1.2])
    np.testing.assert_allclose(obj.joints[0].axis, [0, 0, -1])  # open > closed: axis kept
    with pytest.raises(InvalidChoiceError, match="link_door"):
        load_urdf(urdf_path, ["door_handle"])
    with pytest.raises(InvalidChoiceError, match="door_joint"):
        load_urdf(urdf_path, [], joint_range_override={"hinge": (0, 1)})
    cont = tmp_path / "cont.urdf"
    cont.write_text(URDF.replace('type="revolute"', 'type="continuous"'))
    obj = load_urdf(cont, [])
    assert obj.joint_ranges[0, 1] == pytest.approx(2 * np.pi)
    bad = tmp_path / "bad.urdf"
    bad.write_text(URDF.replace('type="prismatic"', 'type="floating"'))
    with pytest.raises(InvalidArgumentError, match="floating"):
        load_urdf(bad, [])
    with pytest.raises(InvalidArgumentError, match="not found"):
        load_urdf(tmp_path / "missing.urdf", [])


def test_mjcf_import_bodies_joints_meshes(mjcf_path):
    obj = load_mjcf(mjcf_path, {"knob": "knob", "drawer": "front"})
    assert obj.part_names == ["base", "door", "drawer"]  # the knob body merges into the door
    np.testing.assert_allclose(obj.joint_ranges, [[0.0, 1.5], [0.0, 0.3]])
    np.testing.assert_allclose(obj.joints[0].axis, [0, 0, -1])
    assert obj.joints[0].damping == pytest.approx(0.2)
    kinds = sorted(p.kind for part in obj.parts for p in part.primitives)
    assert kinds == ["box", "box", "capsule", "mesh"]  # plane and visual-only sphere dropped
    # the mesh sits where MuJoCo puts it in the original model (mesh offset undone)
    m0 = mujoco.MjModel.from_xml_path(str(mjcf_path))
    d0 = mujoco.MjData(m0)
    mujoco.mj_forward(m0, d0)
    g = int(np.flatnonzero(m0.geom_type == mujoco.mjtGeom.mjGEOM_MESH)[0])
    verts0 = m0.mesh_vert[: m0.mesh_vertnum[0]] @ d0.geom_xmat[g].reshape(3, 3).T + d0.geom_xpos[g]
    shift = obj.parts[0].pos  # recentring moved the whole object
    door = primitive_mesh(next(p for p in obj.parts[1].primitives if p.kind == "mesh"))
    door.apply_transform(obj.part_pose(1))
    np.testing.assert_allclose(
        door.bounds, [verts0.min(0) + shift, verts0.max(0) + shift], atol=1e-6
    )
    knob = next(r for r in obj.grasp_regions if r.name == "knob")
    assert knob.part == "door" and knob.label == "knob"
    q = np.array([0.6, 0.2])
    _check_mjcf_poses(obj, q)
    assert obj.signed_distance([[0.0, 0.0, 0.45]], q)[0] < 0


def test_mjcf_errors(mjcf_path, tmp_path):
    with pytest.raises(InvalidChoiceError, match="'frame', 'door'"):
        load_mjcf(mjcf_path, ["handle"])
    ball = tmp_path / "ball.xml"
    ball.write_text(MJCF.replace('type="slide" axis="1 0 0" range="0 0.3"', 'type="ball"'))
    with pytest.raises(InvalidArgumentError, match="'drawer': ball joint not supported"):
        load_mjcf(ball, [])


def test_a_free_root_body_is_fixed_with_a_note(mjcf_path, tmp_path):
    free = tmp_path / "free.xml"
    free.write_text(
        MJCF.replace(
            '<body name="frame" pos="0 0 0.3">',
            '<body name="frame" pos="0 0 0.3"><freejoint name="float"/>',
        )
    )
    with pytest.warns(
        UserWarning, match=r"free\.xml: dropped the root's free joint\(s\) \['float'\]"
    ):
        obj = load_mjcf(free, ["knob"])
    assert obj.meta["fixed_base"] == ["float"]
    ref = load_mjcf(mjcf_path, ["knob"])
    assert "fixed_base" not in ref.meta
    assert obj.part_names == ref.part_names
    np.testing.assert_allclose(obj.bounds(), ref.bounds(), atol=1e-9)
    np.testing.assert_allclose(obj.joint_origin_world(0), ref.joint_origin_world(0), atol=1e-9)
    # URDF: a floating joint from the root link (an empty "world" link) is fixed the same way.
    urdf = tmp_path / "floating.urdf"
    box = "<collision><geometry><box size='{}'/></geometry></collision>"
    urdf.write_text(
        "<robot name='f'><link name='world'/>"
        f"<link name='a'>{box.format('0.2 0.2 0.2')}</link>"
        f"<link name='b'>{box.format('0.02 0.2 0.2')}</link>"
        "<joint name='float' type='floating'><parent link='world'/><child link='a'/></joint>"
        "<joint name='hinge' type='revolute'><origin xyz='0.1 0 0'/><axis xyz='0 0 1'/>"
        "<parent link='a'/><child link='b'/><limit lower='0' upper='1'/></joint></robot>"
    )
    with pytest.warns(UserWarning, match="free joint"):
        obj = load_urdf(urdf)
    assert obj.meta["fixed_base"] == ["float"] and obj.part_names == ["world", "b"]


@pytest.mark.parametrize("load", [load_mjcf, load_urdf, load_object])
def test_a_file_that_is_not_xml_is_a_one_line_error(load, tmp_path):
    bad = tmp_path / "cabinet.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nf 1 2 1\n")
    with pytest.raises(InvalidArgumentError, match=r"cabinet.obj is not an XML .*file") as e:
        load(bad)
    assert isinstance(e.value, HaoiError) and "\n" not in str(e.value)
    with pytest.raises(InvalidArgumentError, match="not found"):
        load(tmp_path / "missing.xml")


def test_xml_of_the_wrong_kind_and_mujoco_errors_are_one_line(mjcf_path, urdf_path, tmp_path):
    with pytest.raises(InvalidArgumentError, match=r"<robot>, found <mujoco> \(an MJCF file"):
        load_urdf(mjcf_path)
    with pytest.raises(InvalidArgumentError, match=r"<mujoco>, found <robot> \(a URDF file"):
        load_mjcf(urdf_path)
    other = tmp_path / "scene.xml"
    other.write_text("<scene><item/></scene>")
    with pytest.raises(InvalidChoiceError, match="valid values: 'robot', 'mujoco'"):
        load_object(other)
    broken = tmp_path / "broken.xml"
    broken.write_text(MJCF.replace('type="box" size="0.2 0.25 0.3"', 'type="box" size="oops"'))
    with pytest.raises(InvalidArgumentError, match="MuJoCo cannot compile it") as e:
        load_mjcf(broken)
    assert "\n" not in str(e.value)


def test_load_object_reads_either_format_with_default_regions(mjcf_path, urdf_path):
    mj, ur = load_object(mjcf_path), load_object(urdf_path)
    assert mj.meta["format"] == "mjcf" and ur.meta["format"] == "urdf"
    # no graspable names: one region per moving part, the part's box, facing out
    assert [(r.name, r.part, r.label) for r in ur.grasp_regions] == [
        ("link_door", "link_door", "outer face"),
        ("link_drawer", "link_drawer", "outer face"),
    ]
    for r in ur.grasp_regions:  # approached from the face that leads as it opens: +x, both
        t = ur.part_pose(r.part)
        np.testing.assert_allclose(t[:3, :3] @ r.approach, [1, 0, 0], atol=1e-9)
    assert [p.noun for p in mj.parts] == ["base", "door", "drawer"]
    assert load_object(mjcf_path, ["knob"]).grasp_regions[0].name == "knob"
