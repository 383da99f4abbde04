"""The base point clouds of an object: sampled once per (n, seed), read-only, kept LRU."""

from __future__ import annotations

import numpy as np

from haoi_envs.objects import make_object
from haoi_envs.objects.surface_sampling import POINT_CLOUD_CACHE_SIZE, BaseClouds, sample_surface


def test_base_clouds_keep_the_most_recently_used():
    made = []

    def sampler(key):
        def sample():
            made.append(key)
            return key

        return sample

    clouds = BaseClouds()
    for k in range(POINT_CLOUD_CACHE_SIZE):
        clouds.get(k + 1, 0, sampler(k))
    assert clouds.get(1, 0, sampler("again")) == 0  # kept, and now the most recent
    clouds.get(100, 0, sampler("new"))  # drops the least recently used, (2, 0)
    assert clouds.get(1, 0, sampler("again")) == 0
    assert clouds.get(2, 0, sampler("resampled")) == "resampled"
    assert made == [*range(POINT_CLOUD_CACHE_SIZE), "new", "resampled"]


def test_sampled_surface_is_deterministic_read_only_and_on_the_parts():
    obj = make_object("laptop", 0)
    a = sample_surface(obj.part_meshes(), obj.part_names, obj.grasp_regions, 300, 5)
    b = sample_surface(obj.part_meshes(), obj.part_names, obj.grasp_regions, 300, 5)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.graspable, b.graspable)
    assert not a.points.flags.writeable and not a.graspable.flags.writeable
    np.testing.assert_allclose(np.linalg.norm(a.normals, axis=1), 1.0, atol=1e-9)
    assert set(np.unique(a.part_id)) <= set(range(obj.num_parts)) and a.graspable.any()
    # The object's own cloud at q = 0 is this one placed by the part poses.
    pc = obj.sample_point_cloud(300, seed=5)
    poses = obj.part_poses()[a.part_id]
    moved = np.einsum("nij,nj->ni", poses[:, :3, :3], a.points) + poses[:, :3, 3]
    assert np.array_equal(pc.points, moved)
