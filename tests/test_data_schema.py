"""The HAOI-Lang record schema: shapes, dtypes, finite values, clear errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from haoi_envs.data import schema
from haoi_envs.data.errors import InvalidRecordError
from haoi_envs.data.schema import (
    FRAME_FIELDS,
    SCHEMA_VERSION,
    SEQUENCE_FIELDS,
    RejectedAttempt,
    SequenceRecord,
    joint_vector,
)
from haoi_envs.errors import HaoiError, InvalidArgumentError, InvalidChoiceError


def record_kwargs(T: int = 7, J: int = 1, seed: int = 0, **over) -> dict:
    """Valid keyword arguments of a SequenceRecord with random finite arrays."""
    rng = np.random.default_rng(seed)
    axis = np.array([0.0, 1.0, 0.0])
    q = np.linspace(0.0, 1.0, T)[:, None] * np.ones((1, J))
    kw = dict(
        hand_rot=rng.normal(size=(T, 3)),
        hand_pose=rng.normal(size=(T, 45)) * 0.1,
        hand_trans=rng.normal(size=(T, 3)) * 0.1,
        keypoints=rng.normal(size=(T, 21, 3)) * 0.1,
        hand_qpos=rng.normal(size=(T, 27)) * 0.1,
        object_q=q,
        object_J=joint_vector(axis, q[:, 0]),
        contacts=rng.integers(0, 6, size=T),
        penetration=rng.uniform(0, 0.001, size=T),
        hand_shape=np.zeros(10),
        category="laptop",
        instance=3,
        variant="default",
        joint=0,
        task="open",
        start=np.zeros(J),
        goal=np.ones(J),
        grasp_point=np.array([0.1, 0.0, 0.2]),
        grasp_part="screen",
        grasp_region="screen_front_edge",
        grasp_label="front edge",
        grasp_dir=np.array([0.1, 0.0, 0.1]),
        caption="The hand lifts the screen halfway, by 60 degrees.",
        instruction="Please lift the screen halfway.",
        seed=seed,
        timestep=0.04,
    )
    kw.update(over)
    return kw


def test_record_converts_to_stored_dtypes_and_is_read_only():
    r = SequenceRecord(**record_kwargs(T=5, J=2))
    assert r.num_frames == 5 and r.num_joints == 2
    for spec in FRAME_FIELDS + SEQUENCE_FIELDS:
        arr = getattr(r, spec.key)
        assert arr.dtype == np.dtype(spec.dtype), spec.key
        assert not arr.flags.writeable
    assert r.keypoints.shape == (5, 21, 3) and r.object_q.shape == (5, 2)
    assert r.start.shape == (2,) and r.hand_shape.shape == (10,)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.caption = "x"
    with pytest.raises(ValueError):
        r.hand_pose[0, 0] = 1.0


def test_record_copies_its_inputs():
    kw = record_kwargs()
    src = kw["hand_pose"]
    r = SequenceRecord(**kw)
    src[:] = 99.0
    assert float(np.abs(r.hand_pose).max()) < 50.0


@pytest.mark.parametrize(
    "key, bad, expected_text",
    [
        ("hand_pose", np.zeros((7, 44)), "expected shape ('T=7', 45), got (7, 44)"),
        ("keypoints", np.zeros((6, 21, 3)), "got (6, 21, 3)"),
        ("object_J", np.zeros((7, 2)), "got (7, 2)"),
        ("start", np.zeros(2), "expected shape ('J=1',), got (2,)"),
        ("hand_shape", np.zeros(9), "expected shape (10,), got (9,)"),
        ("contacts", np.zeros(7, dtype=np.float64), "expected dtype int32"),
        ("hand_trans", np.array([["a", "b", "c"]] * 7), "expected dtype float32"),
    ],
)
def test_bad_shapes_and_dtypes_name_the_key(key, bad, expected_text):
    with pytest.raises(InvalidRecordError) as e:
        SequenceRecord(**record_kwargs(**{key: bad}))
    assert e.value.key == key
    assert key in str(e.value) and expected_text in str(e.value)
    assert isinstance(e.value, InvalidArgumentError) and isinstance(e.value, HaoiError)


def test_non_finite_values_are_rejected():
    kp = record_kwargs()["keypoints"]
    kp[3, 4, 1] = np.nan
    with pytest.raises(InvalidRecordError, match=r"'keypoints'.*NaN or infinite.*\[3, 4, 1\]"):
        SequenceRecord(**record_kwargs(keypoints=kp))
    with pytest.raises(InvalidRecordError, match="timestep"):
        SequenceRecord(**record_kwargs(timestep=float("inf")))


def test_invalid_choices_and_values():
    with pytest.raises(InvalidRecordError, match="Did you mean 'laptop'"):
        SequenceRecord(**record_kwargs(category="laptpo"))
    with pytest.raises(InvalidRecordError, match="'task'"):
        SequenceRecord(**record_kwargs(task="lift"))
    with pytest.raises(InvalidRecordError, match="joint index"):
        SequenceRecord(**record_kwargs(joint=1))
    with pytest.raises(InvalidRecordError, match="penetration"):
        SequenceRecord(**record_kwargs(penetration=-np.ones(7)))
    with pytest.raises(InvalidRecordError, match="caption"):
        SequenceRecord(**record_kwargs(caption="  "))
    with pytest.raises(InvalidRecordError, match="seed"):
        SequenceRecord(**{**record_kwargs(), "seed": 1.5})
    with pytest.raises(InvalidRecordError, match="hand_rot"):
        SequenceRecord(**record_kwargs(hand_rot=np.zeros((0, 3))))


def test_joint_vector_is_axis_times_value():
    q = np.array([0.0, 0.5, -1.0])
    J = joint_vector([0.0, 0.0, 2.0], q)
    np.testing.assert_allclose(J, [[0, 0, 0], [0, 0, 0.5], [0, 0, -1.0]])
    np.testing.assert_allclose(np.linalg.norm(J, axis=1), np.abs(q))


def test_keys_are_unique_and_constants_match():
    keys = [s.key for s in FRAME_FIELDS + SEQUENCE_FIELDS]
    keys += list(schema.INT_FIELDS + schema.FLOAT_FIELDS + schema.TEXT_FIELDS)
    assert len(keys) == len(set(keys))
    record_fields = {f.name for f in dataclasses.fields(SequenceRecord)}
    assert set(keys) == record_fields
    assert schema.HAND_POSE == "hand_pose" and schema.OBJECT_J == "object_J"
    assert isinstance(SCHEMA_VERSION, int)


def test_rejected_attempt_validates_reason():
    RejectedAttempt("penetration", 3, "open", 0, "edge", "3.1 mm")
    with pytest.raises(InvalidChoiceError, match="rejection reason"):
        RejectedAttempt("too_slow", 3, "open", 0)


def test_the_motion_starts_at_the_first_joint_state_not_the_set_start():
    """``motion_start`` is ``object_q[0]``, for a record and for its raw mapping alike, and
    differs from :data:`START` where the grasp moved the part before the motion began."""
    q = np.linspace(0.3, 1.0, 7)[:, None] * np.ones((1, 2))
    rec = SequenceRecord(**record_kwargs(J=2, object_q=q, start=np.zeros(2)))
    first = schema.motion_start(rec)
    assert first.dtype == np.float64 and first.shape == (2,)
    np.testing.assert_allclose(first, 0.3)
    np.testing.assert_allclose(schema.motion_start(rec.to_dict()), first)
    assert not np.allclose(first, rec.start)
    first[0] = 9.0  # a copy: the record is untouched
    assert rec.object_q[0, 0] == pytest.approx(0.3)
