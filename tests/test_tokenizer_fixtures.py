"""Shared helpers of the tokenizer tests: a tiny configuration and a small fake dataset.

It holds no tests. Importable by name because pytest puts this folder on ``sys.path``.
"""

from __future__ import annotations

from haoi_envs.data.build import BuildConfig, build_dataset
from policies.tokenizer import TokenizerConfig

FAKE_GENERATOR = "test_data_fakes:fake_generator"


def tiny_config(**kw) -> TokenizerConfig:
    """A tokenizer small enough for a few CPU steps in a test."""
    args = dict(codebook_size=32, codebook_dim=16, hidden_dim=32, num_layers=1, num_points=64,
                point_feature_dim=16)  # fmt: skip
    args.update(kw)
    return TokenizerConfig(**args)


def build_fake_dataset(out) -> str:
    """Two categories x 3 instances (one per split) x 6 sequences of 4-6 frames, no physics."""
    build_dataset(
        BuildConfig(out=str(out), categories=("laptop", "box"), instances_per_category=3,
                    grasps_per_instance=8, frames=6, seed=5, generator=FAKE_GENERATOR),
        progress=False,
    )  # fmt: skip
    return str(out)


def build_moved_start_dataset(out, start_offset: float = 0.2) -> str:
    """Laptops (3 instances, one per split) whose ``start`` lies ``start_offset`` rad from
    ``object_q[0]``, as when closing the grasp moved the part."""
    build_dataset(
        BuildConfig(out=str(out), categories=("laptop",), instances_per_category=3,
                    grasps_per_instance=4, frames=5, seed=5, generator=FAKE_GENERATOR,
                    options={"start_offset": start_offset}),
        progress=False,
    )  # fmt: skip
    return str(out)
