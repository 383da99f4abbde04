"""Scene composition by attaching element specs under prefixes (haoi_envs.scene)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from haoi_envs.errors import InvalidArgumentError
from haoi_envs.mjcf import OBJECT_PREFIX, MjcfFragment, SceneOptions, compose_scene
from haoi_envs.scene import (
    SceneElement,
    attach,
    compile_spec,
    compose_model,
    compose_spec,
    fragment_spec,
    scene_spec,
)

# a unit tetrahedron; the second directory's is twice as large
TETRA = "v 0 0 0\nv {s} 0 0\nv 0 {s} 0\nv 0 0 {s}\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
MESH_ASSET = '<mesh name="{p}shell" file="part.obj"/>'
MESH_BODY = (
    '<body name="{p}part" pos="0 0 0.5"><geom name="{p}g" type="mesh" mesh="{p}shell"/></body>'
)


@pytest.fixture()
def mesh_dirs(tmp_path):
    dirs = []
    for name, scale in (("a", 1.0), ("b", 2.0)):
        d = tmp_path / name
        d.mkdir()
        (d / "part.obj").write_text(TETRA.format(s=scale))
        dirs.append(str(d))
    return dirs


def _fragment(meshdir: str, prefix: str = "") -> MjcfFragment:
    return MjcfFragment(
        asset=MESH_ASSET.format(p=prefix),
        worldbody=MESH_BODY.format(p=prefix),
        compiler_meshdir=meshdir,
    )


def _mesh_extent(model: mujoco.MjModel, name: str) -> float:
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MESH, name)
    assert i >= 0, name
    v = model.mesh_vert[model.mesh_vertadr[i] : model.mesh_vertadr[i] + model.mesh_vertnum[i]]
    return float(np.ptp(v, axis=0).max())


def test_elements_keep_their_own_mesh_directories(mesh_dirs):
    a, b = (
        SceneElement(fragment_spec(_fragment(d)), p)
        for d, p in zip(mesh_dirs, ("a/", "b/"), strict=True)
    )
    model = compose_model([a, b])
    assert model.nmesh == 2
    assert _mesh_extent(model, "b/shell") == pytest.approx(2 * _mesh_extent(model, "a/shell"))


def test_exported_text_keeps_each_fragments_mesh_directory(mesh_dirs):
    frags = [_fragment(d, p) for d, p in zip(mesh_dirs, ("a/", "b/"), strict=True)]
    model = mujoco.MjModel.from_xml_string(compose_scene(frags))
    assert _mesh_extent(model, "b/shell") == pytest.approx(2 * _mesh_extent(model, "a/shell"))


def test_names_carry_their_prefix(mesh_dirs):
    spec = fragment_spec(_fragment(mesh_dirs[0]))
    model = compose_model([SceneElement(spec, "left/"), SceneElement(spec, "right/")])
    bodies = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(model.nbody)]
    assert bodies == ["world", "left/part", "right/part"]
    geoms = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) for i in range(model.ngeom)]
    assert geoms == ["floor", "left/g", "right/g"]
    meshes = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_MESH, i) for i in range(model.nmesh)]
    assert meshes == ["left/shell", "right/shell"]


def test_name_clashes_are_refused(mesh_dirs):
    spec = fragment_spec(_fragment(mesh_dirs[0]))
    with pytest.raises(InvalidArgumentError, match="prefix"):
        SceneElement(spec, "")
    with pytest.raises(InvalidArgumentError, match=r"already in the scene.*bodies: a/part"):
        compose_spec([SceneElement(spec, "a/"), SceneElement(spec, "a/")])
    # an already-prefixed fragment in the base and an element that would repeat its names
    with pytest.raises(InvalidArgumentError, match="already in the scene"):
        compose_spec([_fragment(mesh_dirs[1], "a/"), SceneElement(spec, "a/")])
    with pytest.raises(InvalidArgumentError, match="before"):
        compose_spec([SceneElement(spec, "a/"), _fragment(mesh_dirs[1], "b/")])


def test_attach_under_a_body_and_compile_errors(mesh_dirs):
    scene = scene_spec(SceneOptions(floor=False))
    mount = scene.worldbody.add_body(name="mount", pos=[0.0, 0.0, 1.0])
    attach(scene, SceneElement(fragment_spec(_fragment(mesh_dirs[0])), "m/"), body=mount)
    model = compile_spec(scene)
    part = model.body("m/part").id
    assert model.body_parentid[part] == model.body("mount").id
    bad = MjcfFragment(worldbody='<body name="x"><geom type="mesh" mesh="missing"/></body>')
    with pytest.raises(InvalidArgumentError, match="does not compile"):
        compose_model([SceneElement(fragment_spec(bad), "x/")])


def test_object_and_hand_elements_match_their_fragments():
    from haoi_envs.hand import build_hand_element, build_hand_fragment
    from haoi_envs.objects import make_object

    obj = make_object("laptop", 3)
    element, names = build_hand_element(skin=False)
    fragment = build_hand_fragment(skin=False)
    a = compose_model([obj.to_element(), element])
    b = mujoco.MjModel.from_xml_string(
        compose_scene([obj.to_mjcf(OBJECT_PREFIX), fragment.fragment])
    )
    for kind, n in ((mujoco.mjtObj.mjOBJ_BODY, "nbody"), (mujoco.mjtObj.mjOBJ_JOINT, "njnt")):
        assert [mujoco.mj_id2name(a, kind, i) for i in range(getattr(a, n))] == [
            mujoco.mj_id2name(b, kind, i) for i in range(getattr(b, n))
        ]
    for field in ("qpos0", "body_pos", "body_quat", "geom_size", "body_mass", "actuator_ctrlrange"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert names.site_names == fragment.site_names
    assert names.actuator_names == fragment.actuator_names
    assert names.body_names == fragment.body_names
