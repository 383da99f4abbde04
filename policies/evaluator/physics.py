"""Physics success of motions: each replayed in MuJoCo with the object moved only through
contact (:func:`policies.lm.physics_check.physics_check`), against the instructed target.

Keyframe hand parameters are upsampled to the source rate (:func:`policies.lm.sequences.upsample`:
slerp for rotations, linear for the rest) and turned into the MANO-like hand's joint targets.
"""

from __future__ import annotations

import numpy as np

from policies.evaluator.motions import MotionSet


def motion_sequence(motions: MotionSet, i: int, num_joints: int, stride: int, timestep: float):
    """Dataset-format arrays (``hand_qpos``, ``object_q``, ``joint``, ``timestep``) of motion i
    at the source rate."""
    from haoi_envs.data.schema import HAND_QPOS, JOINT, OBJECT_Q, TIMESTEP
    from haoi_envs.hand.mjcf import continuous_wrist_angles, params_to_qpos
    from policies.lm.sequences import upsample

    j = int(motions.joint[i])
    q = np.repeat(motions.start[i, :num_joints][None], motions.num_frames, 0)
    q[:, j] += motions.joint_delta[i]
    rot_k, pose_k, trans_k, _ = motions.hand_params(i)
    rot, pose, trans, extra = upsample(rot_k, pose_k, trans_k, {"q": q}, stride)
    qpos = params_to_qpos(rot, trans, pose, clip=True)
    qpos[:, 3:6] = continuous_wrist_angles(qpos[:, 3:6])
    return {HAND_QPOS: qpos, OBJECT_Q: extra["q"], JOINT: j, TIMESTEP: float(timestep)}


class PhysicsJudge:
    """Replays motions in the registered MANO-like environments (one per object, reused).

    Args:
        stride: source frames per keyframe.
    """

    def __init__(self, stride: int):
        self.stride = stride
        self._envs: dict = {}

    def _env(self, key):
        import gymnasium as gym

        from haoi_envs.envs.registration import env_id

        if key not in self._envs:
            env = gym.make(env_id(key[0], "MANO"), instance=key[1], variant=key[2] or None)
            env = env.unwrapped
            env.reset(seed=0)
            self._envs[key] = env
        return self._envs[key]

    def __call__(
        self, motions: MotionSet, idx: np.ndarray, timesteps: np.ndarray, targets: np.ndarray
    ) -> list[bool]:
        """Whether each motion of ``idx`` brings its joint within tolerance of its target.

        Args:
            motions: the motions (with hand parameters).
            idx: (M,) motions to replay.
            timesteps: (M,) source seconds per frame of each.
            targets: (M,) the moved joint's instructed target of each, rad or m.
        """
        from policies.lm.physics_check import physics_check

        out = []
        for i, dt, tgt in zip(idx, timesteps, targets, strict=True):
            key = tuple(motions.object_keys[i])
            env = self._env(key)
            seq = motion_sequence(motions, int(i), env.obj.num_joints, self.stride, float(dt))
            r = physics_check(seq, key[0], key[1], key[2] or None, target=float(tgt), env=env)
            out.append(bool(r.success))
        return out

    def close(self) -> None:
        """Closes the environments."""
        for env in self._envs.values():
            env.close()
        self._envs.clear()
