"""RetargetConfig goes to and from JSON through the shared JsonConfig and refuses booleans."""

from __future__ import annotations

import json

import numpy as np
import pytest

from haoi_envs.config import JsonConfig
from haoi_envs.errors import InvalidArgumentError
from robots.retarget import RetargetConfig


def test_is_a_json_config_and_round_trips_to_an_equal_config(tmp_path):
    cfg = RetargetConfig(
        mode="object", input_frame="camera", placement=(0.1, -0.2, 0.4), scale=1.25, max_iters=7
    )
    assert isinstance(cfg, JsonConfig)
    back = RetargetConfig.from_json(cfg.to_json())
    assert back == cfg
    assert isinstance(back.placement, tuple) and back.placement == (0.1, -0.2, 0.4)
    assert RetargetConfig.from_dict(cfg.to_dict()) == cfg
    assert RetargetConfig.load(cfg.save(tmp_path / "retarget.json")) == cfg
    assert RetargetConfig.from_json(RetargetConfig().to_json()) == RetargetConfig()


def test_json_text_is_compact_with_sorted_keys():
    text = RetargetConfig().to_json()
    assert "\n" not in text
    d = json.loads(text)
    assert list(d) == sorted(d) and d["placement"] == [0.0, 0.0, 0.3] and d["scale"] is None
    assert text == json.dumps(d, sort_keys=True)


def test_an_unknown_key_is_refused_naming_the_nearest_valid_one():
    d = {**RetargetConfig().to_dict(), "max_iter": 3}
    with pytest.raises(
        InvalidArgumentError,
        match=r"unknown RetargetConfig field.*\['max_iter'\].*Did you mean 'max_iters'",
    ):
        RetargetConfig.from_dict(d)
    with pytest.raises(InvalidArgumentError, match="Did you mean 'weight_tips'"):
        RetargetConfig.from_json('{"weight_tip": 1.0}')


def test_bad_json_is_refused():
    with pytest.raises(InvalidArgumentError, match="RetargetConfig is not valid JSON"):
        RetargetConfig.from_json("{")
    with pytest.raises(InvalidArgumentError, match="must be a JSON object"):
        RetargetConfig.from_json("[1, 2]")
    with pytest.raises(InvalidArgumentError, match="placement"):
        RetargetConfig.from_json('{"placement": 5}')


@pytest.mark.parametrize("name", ["max_iters", "init_iters", "fit_frames", "contact_press_ramp"])
@pytest.mark.parametrize("bad", [True, False, 0, -1, 2.0, "3"])
def test_an_int_field_refuses_booleans_and_values_below_one(name, bad):
    with pytest.raises(InvalidArgumentError, match=rf"{name} must be an integer >= 1"):
        RetargetConfig(**{name: bad})


@pytest.mark.parametrize("name", ["weight_tips", "robust_delta", "contact_press", "prediction"])
@pytest.mark.parametrize("bad", [True, False, -1e-3, float("nan"), float("inf"), "1"])
def test_a_float_field_refuses_booleans_and_bad_numbers(name, bad):
    with pytest.raises(InvalidArgumentError, match=rf"{name} must be a finite number >= 0"):
        RetargetConfig(**{name: bad})


def test_bool_refused_for_scale_limit_gain_and_placement():
    for bad in (True, 0.0, -1.0, float("nan")):
        with pytest.raises(InvalidArgumentError, match="scale"):
            RetargetConfig(scale=bad)
    for bad in (True, 0.0, 1.5):
        with pytest.raises(InvalidArgumentError, match=r"limit_gain must be a finite number > 0"):
            RetargetConfig(limit_gain=bad)
    for bad in ((True, 0.0, 0.3), (0.0, 0.3), (0.0, float("nan"), 0.3), 5):
        with pytest.raises(InvalidArgumentError, match="placement must be 3 finite numbers"):
            RetargetConfig(placement=bad)  # type: ignore[arg-type]


def test_the_bounds_are_kept():
    cfg = RetargetConfig(
        limit_gain=1.0, prediction=0, max_iters=1, scale=2, placement=np.array([0, 0, 0.5])
    )
    assert cfg.limit_gain == 1.0 and cfg.prediction == 0 and cfg.max_iters == 1
    assert cfg.placement == (0.0, 0.0, 0.5) and all(type(v) is float for v in cfg.placement)
    assert cfg.replace(max_iters=3).max_iters == 3
    with pytest.raises(InvalidArgumentError, match="max_iters"):
        cfg.replace(max_iters=True)
    assert cfg.group_weights == dict.fromkeys(
        ("wrist", "knuckles", "middle_joints", "distal_joints", "tips"), 1.0
    )
