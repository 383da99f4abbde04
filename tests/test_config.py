"""Every configuration dataclass validates itself and goes to and from JSON the same way."""

from __future__ import annotations

import json

import pytest

from haoi_envs.config import JsonConfig, check_float, check_int
from haoi_envs.data.build import BuildConfig
from haoi_envs.errors import HaoiError
from policies.evaluator.config import EvaluatorConfig, EvaluatorTrainConfig
from policies.imitation.config import ImitationConfig
from policies.lm.config import LMConfig
from policies.tokenizer.config import TokenizerConfig
from robots.demos.config import DemoBuildConfig

CONFIGS = {
    "tokenizer": (TokenizerConfig, {}, "codebook_size"),
    "lm": (LMConfig, {}, "d_model"),
    "evaluator": (EvaluatorConfig, {}, "feature_dim"),
    "evaluator training": (EvaluatorTrainConfig, {"data": "d", "out": "o"}, "steps"),
    "imitation": (ImitationConfig, {"demos": "d", "out": "o"}, "epochs"),
    "demos build": (DemoBuildConfig, {"data": "d", "out": "o"}, "workers"),
    "data build": (BuildConfig, {"out": "o"}, "instances_per_category"),
}


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_round_trip_through_json_and_a_file(name, tmp_path):
    cls, args, _ = CONFIGS[name]
    cfg = cls(**args)
    assert isinstance(cfg, JsonConfig)
    text = cfg.to_json()
    assert isinstance(text, str) and json.loads(text) == cfg.to_dict()
    assert cls.from_json(text) == cfg
    assert cls.load(cfg.save(tmp_path / "c.json")) == cfg


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_unknown_keys_and_booleans_are_refused_with_the_valid_choices(name):
    cls, args, int_field = CONFIGS[name]
    d = {**cls(**args).to_dict(), f"{int_field}x": 1}
    with pytest.raises(
        HaoiError, match=rf"unknown keys \['{int_field}x'\].*Did you mean '{int_field}'"
    ):
        cls.from_dict(d)
    with pytest.raises(HaoiError, match=rf"{int_field}.*integer"):
        cls(**{**args, int_field: True})
    with pytest.raises(HaoiError, match="not valid JSON"):
        cls.from_json("{")


def test_number_checks():
    check_int("n", 3, 1)
    check_float("x", 0.5, 0.0, 1.0)
    for bad in (True, 0, 2.0, "3"):
        with pytest.raises(HaoiError, match="n must be an integer >= 1"):
            check_int("n", bad, 1)
    for bad in (False, float("nan"), 0.0, 2):
        with pytest.raises(HaoiError, match=r"x must be a finite number > 0\.0 and <= 1\.0"):
            check_float("x", bad, 0.0, 1.0, open_lo=True)


def test_command_defaults_are_the_configs_defaults():
    from haoi_envs.cli.main import build_parser
    from haoi_envs.config import field_default

    parser = build_parser()
    build = parser.parse_args(["data", "build", "--out", "o"])
    demos = parser.parse_args(["demos", "build", "--data", "d", "--out", "o"])
    imit = parser.parse_args(["imitate", "--demos", "d", "--out", "o"])
    for args, cls, pairs in (
        (build, BuildConfig, {"instances_per_category": "instances_per_category",
                              "grasps_per_instance": "grasps_per_instance", "frames": "frames"}),
        (demos, DemoBuildConfig, {"hold_steps": "hold_steps", "squeeze": "squeeze"}),
        (imit, ImitationConfig, {"epochs": "epochs", "lr": "learning_rate",
                                 "dagger_episodes": "dagger_episodes"}),
    ):  # fmt: skip
        for flag, field in pairs.items():
            assert getattr(args, flag) == field_default(cls, field), (cls.__name__, field)
    with pytest.raises(HaoiError, match="Did you mean 'epochs'"):
        field_default(ImitationConfig, "epoch")
