"""A tiny real dataset and its ShadowHand demos, built once per test session (no tests here).

Importable by name because pytest puts this folder on ``sys.path``.
"""

from __future__ import annotations

from pathlib import Path

_CACHE: dict[str, Path] = {}


def tiny_demos(tmp_path_factory) -> tuple[Path, Path]:
    """(dataset dir, demos root): 3 physics-valid laptop sequences (one instance, train split)
    and the demos ``haoi demos build`` makes of the first two."""
    if "demos" not in _CACHE:
        from haoi_envs.data.build import BuildConfig, build_dataset
        from robots.demos import DemoBuildConfig, build_demos

        root = tmp_path_factory.mktemp("imitation")
        data = root / "data"
        build_dataset(
            BuildConfig(out=str(data), categories=("laptop",), instances_per_category=1,
                        grasps_per_instance=3, targets_per_instance=2, workers=1, seed=0),
            progress=False,
        )  # fmt: skip
        demos = root / "demos"
        build_demos(DemoBuildConfig(data=str(data), out=str(demos), limit=2), progress=False)
        _CACHE["data"], _CACHE["demos"] = data, demos
    return _CACHE["data"], _CACHE["demos"]


def tiny_point_demos(tmp_path_factory) -> Path:
    """The demos root of the same first two sequences built with ``obs_mode="state+points"``
    and 32 points (dict observations)."""
    if "point_demos" not in _CACHE:
        from robots.demos import DemoBuildConfig, build_demos

        data, _ = tiny_demos(tmp_path_factory)
        demos = tmp_path_factory.mktemp("imitation_points") / "demos"
        build_demos(
            DemoBuildConfig(data=str(data), out=str(demos), limit=2, obs_mode="state+points",
                            num_points=32),
            progress=False,
        )  # fmt: skip
        _CACHE["point_demos"] = demos
    return _CACHE["point_demos"]
