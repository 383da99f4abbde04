"""The ShadowHand spec is built by MjSpec editing; its MJCF export recompiles to the same model."""

from __future__ import annotations

import ast
import inspect

import mujoco
import numpy as np
import pytest

from robots.shadow import hand_xml
from robots.shadow.assets import ORIGINAL_PREFIX
from robots.shadow.hand_xml import shadow_hand_spec, shadow_hand_xml
from robots.shadow.model import build_shadow_model, shadow_spec

NAMED = (
    (mujoco.mjtObj.mjOBJ_BODY, "nbody"),
    (mujoco.mjtObj.mjOBJ_JOINT, "njnt"),
    (mujoco.mjtObj.mjOBJ_GEOM, "ngeom"),
    (mujoco.mjtObj.mjOBJ_SITE, "nsite"),
    (mujoco.mjtObj.mjOBJ_ACTUATOR, "nu"),
    (mujoco.mjtObj.mjOBJ_TENDON, "ntendon"),
    (mujoco.mjtObj.mjOBJ_SENSOR, "nsensor"),
    (mujoco.mjtObj.mjOBJ_MESH, "nmesh"),
    (mujoco.mjtObj.mjOBJ_MATERIAL, "nmat"),
)
ARRAYS = (
    "body_pos body_quat body_mass body_gravcomp jnt_range jnt_axis dof_damping dof_armature "
    "geom_size geom_pos geom_contype geom_conaffinity geom_friction geom_solref geom_solimp "
    "actuator_gainprm actuator_biasprm actuator_ctrlrange actuator_forcerange site_pos "
    "tendon_range wrap_objid pair_geom1 pair_geom2"
).split()


def _names(model: mujoco.MjModel) -> list[list[str]]:
    return [
        [mujoco.mj_id2name(model, obj, i) for i in range(getattr(model, n))] for obj, n in NAMED
    ]


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return shadow_hand_spec().compile()


def test_module_does_not_use_elementtree():
    tree = ast.parse(inspect.getsource(hand_xml))
    imported = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    imported += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert not [m for m in imported if m.startswith("xml")], imported


def test_exported_xml_recompiles_to_the_spec_model(model):
    text = shadow_hand_xml()
    assert ORIGINAL_PREFIX not in text and "forearm" not in text
    again = mujoco.MjModel.from_xml_string(text)
    assert _names(again) == _names(model)
    for key in ("nq", "nv", "nu", "npair", "nwrap", "nmeshvert", "neq", "ntex"):
        assert getattr(again, key) == getattr(model, key), key
    for key in ARRAYS:  # to_xml writes 6 significant digits
        np.testing.assert_allclose(getattr(again, key), getattr(model, key), rtol=1e-5, atol=1e-6)


def test_original_extras_are_dropped(model):
    assert model.ntex == 0 and model.nmat == 2
    assert all(not n.startswith(ORIGINAL_PREFIX) for names in _names(model) for n in names if n)
    for key in ("nuser_body", "nuser_jnt", "nuser_site", "nuser_tendon", "nuser_actuator"):
        assert getattr(model, key) == 0, key
    assert model.nmesh == 10 and model.body_mass[1] == pytest.approx(hand_xml.WRAPPER_MASS)


def test_each_spec_is_new_and_the_attached_model_matches(model):
    a, b = shadow_spec(), shadow_spec()
    assert a is not b
    a.body("palm").add_site(name="extra")
    assert b.compile().nsite == model.nsite
    prefixed, _ = build_shadow_model()
    expected = [["shadow/" + n if n != "world" else n for n in ns] for ns in _names(model)]
    assert _names(prefixed)[:-1] == expected[:-1]  # materials: the scene adds its floor's
    np.testing.assert_array_equal(prefixed.body_pos, model.body_pos)
    np.testing.assert_array_equal(prefixed.actuator_gainprm, model.actuator_gainprm)
