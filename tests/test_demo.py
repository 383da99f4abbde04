"""``haoi demo``: an instruction to a ShadowHand moving a held-out object (shipped models)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from haoi_envs.cli.main import main
from haoi_envs.demo_stages import STAGES, StageResult, compose_panels, load_stage, timeline
from haoi_envs.errors import HaoiError
from robots.demos.refinement import REFINEMENTS


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    rc = main(["demo", "--out", str(out), "--size", "64", "--proposals", "3", "--quiet"])
    return rc, out


def test_demo_runs_the_three_stages_and_writes_video_and_metrics(demo_run, capsys):
    import imageio.v3 as iio

    rc, out = demo_run
    assert rc == 0
    m = json.loads((out / "metrics.json").read_text())
    assert list(m["panels"]) == list(STAGES)
    g = m["panels"]["propose"]
    assert g["category"] == "laptop" and g["instance"] in (10, 14)  # a held-out laptop
    assert g["unit"] == "deg" and g["target"] == pytest.approx(90.0, abs=0.01)
    assert 1 <= g["proposals_checked"] <= 3
    if g["success"]:  # the physics check's verdict: within 5 degrees of the target
        assert abs(g["reached"] - 90.0) <= 5.0
    t = m["panels"]["transfer"]
    assert 0 < t["retarget_error_mm"] < 30 and t["steps"] > 0
    if not t["success"]:  # lost: every refinement of the builder was tried
        assert t["retarget_attempts"] == 1 + len(REFINEMENTS)
    assert isinstance(m["panels"]["policy"]["success"], bool)
    for f in ("generated.npz", "retargeted.npz", "episode.json"):
        assert (out / f).stat().st_size > 0
    video = iio.imread(out / "demo.mp4")
    assert video.ndim == 4 and video.shape[2] >= 3 * 64 and video.shape[1] % 16 == 0
    assert m["seconds"]["total"] < 120


def test_demo_refuses_to_overwrite_and_reads_what_it_cannot(demo_run, capsys):
    _, out = demo_run
    assert main(["demo", "--out", str(out), "--quiet"]) == 2
    assert "already exists; pass --overwrite" in capsys.readouterr().err
    assert main(["demo", "Open it to 90 degrees.", "--out", str(out / "x"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "names no object" in err and "laptop" in err and "--category" in err
    assert main(["demo", "Do something with the laptop.", "--out", str(out / "y"), "--quiet"]) == 2
    assert "says neither how far nor to where" in capsys.readouterr().err


def test_every_stage_is_installed():
    for name in STAGES:
        assert callable(load_stage(name))
    with pytest.raises(Exception, match="no demo stage 'nope' installed"):
        load_stage("nope")


def test_panels_play_on_one_clock_and_hold_their_last_frame():
    a = StageResult("a", np.zeros((10, 32, 32, 3), np.uint8), 0.1)  # 1 s
    b = StageResult("b", np.full((5, 32, 32, 3), 255, np.uint8), 0.04)  # 0.2 s
    idx = timeline([a, b], fps=10, speed=1.0, hold_s=0.5)
    assert len(idx) == 15 and idx[0] == (0, 0)
    assert idx[3] == (3, 4) and idx[-1] == (9, 4)
    empty = StageResult("c", np.zeros((0, 1, 1, 3), np.uint8), 1.0, note="none ships")
    v = compose_panels([a, b, empty], "Open it.", fps=10, speed=0.5)
    assert v.dtype == np.uint8 and v.shape[1] % 16 == 0 and v.shape[2] % 16 == 0
    assert len(v) == round((1.0 / 0.5 + 1.5) * 10)


def test_instructions_resolve_to_a_held_out_object_a_joint_and_a_goal(tmp_path):
    from haoi_envs.demo_stages import DemoRequest
    from policies.defaults import read_manifest
    from policies.lm.demo_stage import resolve

    obj, j, start, goal, task, _ = resolve(DemoRequest("Close the dishwasher door.", str(tmp_path)))
    assert obj.category == "dishwasher" and task == "close"
    assert obj.instance == read_manifest()["test_instances"]["dishwasher"][0]
    lo, hi = obj.joint_ranges[j]
    assert start[j] == pytest.approx(hi) and goal[j] == pytest.approx(lo)  # all the way
    obj, j, start, goal, task, _ = resolve(
        DemoRequest("Open the right temple of the eyeglasses by 30 degrees.", str(tmp_path))
    )
    assert obj.joints[j].name == "temple_right_hinge" and task == "open"
    assert goal[j] - start[j] == pytest.approx(np.radians(30))
    obj, *_ = resolve(
        DemoRequest("Open it to 40 degrees.", str(tmp_path), category="box", instance=3)
    )
    assert (obj.category, obj.instance) == ("box", 3)


def test_openings_start_ajar_where_the_dataset_starts_them(tmp_path):
    """Every laptop grasp is a hook, which the synthesis never starts from fully closed: the
    demo opens from the same room, so the shipped models see a start their data holds."""
    from haoi_envs.data.grasps import HOOK_MIN_START
    from haoi_envs.data.synthesis import ROOM_STRATEGIES, room_fraction
    from haoi_envs.demo_stages import DemoRequest
    from haoi_envs.objects import make_object
    from policies.lm.demo_stage import resolve

    laptop = make_object("laptop", 0)
    assert room_fraction(laptop, "screen", "open") == HOOK_MIN_START
    assert room_fraction(laptop, "screen", "close") == 0.0  # closing pushes: no room
    assert room_fraction(make_object("stapler", 0), "arm", "open") == 0.0  # "top" wraps
    glasses = make_object("eyeglasses", 0)
    assert room_fraction(glasses, "temple_left", "open") == ROOM_STRATEGIES["pinch"]
    assert room_fraction(glasses, "frame", "open") == 0.0  # a part without regions
    with pytest.raises(HaoiError, match="task"):
        room_fraction(laptop, "screen", "lift")

    obj, j, start, goal, task, _ = resolve(
        DemoRequest("Open the laptop's screen to 90 degrees", str(tmp_path))
    )
    lo, hi = obj.joint_ranges[j]
    assert task == "open" and start[j] == pytest.approx(lo + HOOK_MIN_START * (hi - lo))
    assert start[j] > 0.2 and goal[j] == pytest.approx(np.pi / 2)
    assert room_fraction(glasses, "temple_left", "open", strategies=("hook",)) == 0.0
    obj, j, start, goal, _, _ = resolve(  # pinches grip a closed part from beside it
        DemoRequest("Open the right temple of the eyeglasses by 30 degrees.", str(tmp_path))
    )
    assert start[j] == pytest.approx(obj.joint_ranges[j][0])
    with pytest.raises(HaoiError, match="hook"):
        room_fraction(laptop, "screen", "open", strategies=("hooks",))
    obj, j, start, _, _, _ = resolve(DemoRequest("Open the cabinet door.", str(tmp_path)))
    assert start[j] == pytest.approx(obj.joint_ranges[j][0])  # a handle needs no room


def test_the_part_named_picks_the_variant_and_units_must_fit_it(tmp_path):
    from haoi_envs.demo_stages import DemoRequest
    from policies.lm.demo_stage import resolve
    from policies.lm.errors import LMInputError

    obj, *_ = resolve(DemoRequest("Open the dishwasher door to 70 degrees.", str(tmp_path)))
    assert obj.variant == "door" and obj.joints[0].type == "revolute"
    obj, *_ = resolve(DemoRequest("Pull out the dishwasher rack by 20 cm.", str(tmp_path)))
    assert obj.variant == "rack" and obj.joints[0].type == "prismatic"
    with pytest.raises(LMInputError, match=r"gives an angle.*give the amount in cm"):
        resolve(DemoRequest("Open the dishwasher rack to 70 degrees.", str(tmp_path)))
