"""Physics-free sequence generators for the dataset storage and build tests.

It holds no tests. Importable by name (``test_data_fakes:fake_generator``) from spawned worker
processes, because pytest puts this folder on ``sys.path`` and spawned children inherit it.
"""

from __future__ import annotations

import os

import numpy as np

from haoi_envs.data.build import UnitResult, unit_generator
from haoi_envs.data.captions import MotionFacts, describe
from haoi_envs.data.schema import RejectedAttempt, SequenceRecord, joint_vector

JOINTS = {"eyeglasses": 2}
REASONS = ("goal_not_reached", "penetration", "lost_contact")


def fake_record(
    category: str, instance: int, k: int, seed: int, frames: int, start_offset: float = 0.0
) -> SequenceRecord:
    """A valid record whose length varies with k (frames - k % 3).

    ``start_offset`` (rad) sets ``start`` that far from ``object_q[0]``, as when closing the
    grasp moved the part.
    """
    rng = np.random.default_rng([seed, instance, k])
    T = frames - (k % 3)
    J = JOINTS.get(category, 1)
    task = "open" if k % 2 == 0 else "close"
    lo, hi = 0.0, 1.5
    a, b = (0.0, 0.3 + 0.1 * (k % 10)) if task == "open" else (1.2, 0.1 * (k % 5))
    q = np.zeros((T, J))
    q[:, 0] = np.linspace(a, b, T)
    gp = rng.uniform(-0.1, 0.1, 3)
    facts = MotionFacts(category, "lid", "revolute", a, b, (lo, hi), "front edge", tuple(gp),
                        ((-0.1, -0.1, 0.0), (0.1, 0.1, 0.02)), (0.0, 0.0, 0.0))  # fmt: skip
    d = describe(facts, seed=seed * 1000 + k)
    return SequenceRecord(
        hand_rot=rng.normal(size=(T, 3)) * 0.1,
        hand_pose=rng.normal(size=(T, 45)) * 0.1,
        hand_trans=rng.normal(size=(T, 3)) * 0.1,
        keypoints=rng.normal(size=(T, 21, 3)) * 0.1,
        hand_qpos=rng.normal(size=(T, 27)) * 0.1,
        object_q=q,
        object_J=joint_vector([0.0, 1.0, 0.0], q[:, 0]),
        contacts=rng.integers(1, 6, size=T),
        penetration=rng.uniform(0, 0.001, size=T),
        hand_shape=np.zeros(10),
        category=category,
        instance=instance,
        variant="default",
        joint=0,
        task=task,
        start=q[0] + start_offset,
        goal=q[-1],
        grasp_point=gp,
        grasp_part="lid",
        grasp_region="lid_front_edge",
        grasp_label="front edge",
        grasp_dir=gp - np.array([0.0, 0.0, 0.05]),
        caption=d.caption,
        instruction=d.instruction,
        seed=seed * 1000 + k,
        timestep=0.04,
    )


@unit_generator(version="1")
def fake_generator(unit, config) -> UnitResult:
    """``grasps_per_instance`` attempts; every fourth is rejected.

    Options: ``fail_instances`` (raise ValueError); ``interrupt_instance`` (raise
    KeyboardInterrupt while the file ``interrupt_flag`` exists); ``calls_dir`` (touch a file per
    call, to count them); ``start_offset`` (see :func:`fake_record`).
    """
    opts = config.options
    calls = opts.get("calls_dir")
    if calls:
        os.makedirs(calls, exist_ok=True)
        n = len(os.listdir(calls))
        open(os.path.join(calls, f"{unit.category}-{unit.instance}-{n}"), "w").close()
    if unit.instance in opts.get("fail_instances", ()):
        raise ValueError(f"synthetic failure of instance {unit.instance}")
    flag = opts.get("interrupt_flag")
    if unit.instance == opts.get("interrupt_instance", -1) and flag and os.path.exists(flag):
        raise KeyboardInterrupt
    seed = unit.seed(config.seed)
    records, rejected = [], []
    for k in range(config.grasps_per_instance):
        if k % 4 == 3:
            rejected.append(RejectedAttempt(REASONS[k % 3], seed * 1000 + k, "open", 0, "edge"))
        else:
            records.append(
                fake_record(
                    unit.category,
                    unit.instance,
                    k,
                    seed,
                    config.frames,
                    opts.get("start_offset", 0.0),
                )
            )
    return UnitResult(tuple(records), tuple(rejected), {"joint_names": ["hinge"]}, 0.0)
