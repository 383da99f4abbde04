"""Physics-aware refinement: other contact settings, tried in turn on a sequence the physics lost.

The ``"object"`` retargeting mode puts the ShadowHand's fingers where the human's touched the
moved part (``robots.retarget.object_terms``). Its contact settings are one compromise across
grasps: a pinch on the 5-8 mm tube of a scissors ring lying flat, or the front end of a stapler's
arm, can slip through it, although a deeper press or a wider contact reach holds the very same
grasp (and would push others off the part). So when the tracked episode of a sequence ends with
the object short of its goal, the demos builder retargets the sequence again with the next
settings of :data:`REFINEMENTS` and tracks it again, until one makes the object follow or the
list ends; the physics (the environment's own success) judges each attempt, and the first
attempt that succeeds is the demonstration. A sequence the first settings already carry costs
nothing more.

The list was chosen on train-split sequences of the README's dataset: 40 per category of
scissors, stapler, eyeglasses and dishwasher, whose 35 failures were tracked again with 11
candidate settings; each of the first three entries is the candidate that recovered the most
failures the ones before it left (24, then 4, then 2). Of the last 5, ten further settings
(slower wrist, more squeeze or overshoot, larger press or reach, contact weight) recovered at
most 1; the last entry, which changes the grasp itself (:mod:`robots.retarget.hole_hook`) and so
comes last, recovered 2. It is measured on the test split by ``benchmarks/bench_transfer.py``.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Refinement:
    """One alternative setting of the ``"object"`` retargeting mode.

    Attributes:
        name: short label (recorded in a demo's ``extra["refinement"]``).
        overrides: ``(RetargetConfig field, value)`` pairs applied over the build's settings
            (``robots.retarget.object_scene.ObjectRetargeters.get``).
    """

    name: str
    overrides: tuple[tuple[str, float | bool], ...]


REFINEMENTS: tuple[Refinement, ...] = (
    Refinement(
        "press 20 mm, reach 15 mm, gap 0",
        (("contact_press", 0.02), ("contact_distance", 0.015), ("contact_gap", 0.0)),
    ),
    Refinement("reach 20 mm, gap 0", (("contact_distance", 0.02), ("contact_gap", 0.0))),
    Refinement("press 30 mm, reach 20 mm", (("contact_press", 0.03), ("contact_distance", 0.02))),
    Refinement(
        "index hooked in a hole, contact weight 30", (("hole_hook", True), ("contact_weight", 30.0))
    ),
)
"""The alternatives, in the order they are tried after the build's own settings (lengths in
metres in the overrides: ``contact_press`` how deep the contacting fingers are pressed into the
part, ``contact_distance`` how near a human finger segment must come to the part to count as a
contact, ``contact_gap`` the robot finger's distance from the surface at a contact target;
``hole_hook`` puts the index fingertip inside a hole of the part, ``contact_weight`` (1/m)
makes the contact targets outweigh the keypoints)."""


def refinements_for(mode: str, count: int) -> tuple[Refinement | None, ...]:
    """The settings a sequence is tracked with, in order: ``None`` (the build's own) first,
    then up to ``count`` of :data:`REFINEMENTS` in the ``"object"`` mode (the others have no
    contact settings to change).

    Args:
        mode: retargeting mode (``robots.retarget.config.MODES``).
        count: how many refinements at most (0: none).
    """
    if mode != "object":
        return (None,)
    return (None, *REFINEMENTS[: max(int(count), 0)])
