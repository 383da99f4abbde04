"""Functional retargeting: does the ShadowHand move each category's object as the human hand did?

Per category, ``--per-category`` held-out sequences (default: the test split) are taken evenly
spaced over the split's trackable sequences (so every held-out instance is represented; a
sequence whose goal is within the task tolerance of its start is refused by the env and skipped,
with a count). Each is retargeted in its object's frame at scale 1 with the object in the IK
model (``robots.retarget.object_scene``) and tracked in ``haoi_envs/<Category>-Shadow-v0`` by the
tracking expert exactly as the demos builder does it (``robots.demos.builder.track_sequence``:
the first retargeted frame as the start, one reference frame per env step, the hand carried on
past the goal with the part while it lags (``DemoBuildConfig.overshoot``, rows of their own with
``--overshoot 0 1``), ``hold_steps`` after that), with the expert's ``squeeze`` each mode uses
for the category
(``robots.demos.config.tracking_squeeze``). A sequence's object *followed* when the env reports
``success`` (the instructed joint within the task tolerance of its goal) before the steps run
out; a sequence the retargeter or the env refuses counts as not followed, as in the builder.

Every ``--mode`` given runs on the same sequences in the same process, so the first (by default
the plain keypoint mode, ``"keypoints"``) is the baseline row. Reported per category and mode:
followed count and rate with a 95% Wilson score interval, the mean keypoint error (mm, robot
keypoint sites to the scale-1 human keypoints, over every solved frame and keypoint), the
retargeting time per frame (ms: the solve loop, the object mode's per-sequence preparation
included; its ratio to the baseline's in brackets) and the wall time per sequence (s,
retargeting and tracking). Every row runs on a sequence before the next sequence, so the times
are paired (a shared machine's speed drifts over minutes); compare times within one run only.

Run: ``python benchmarks/bench_transfer.py [--data /tmp/lm/data] [--per-category 30]
[--mode keypoints object] [--overshoot 0 1] [--json out.json]``
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from dataclasses import asdict, dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from haoi_envs.constants import CATEGORIES  # noqa: E402
from haoi_envs.stats import wilson  # noqa: E402

WILSON_Z = 1.959963984540054
"""z of a two-sided 95% interval."""
TARGET_FOLLOWED = 0.95
"""The issue's target: at least this followed rate in every category."""


@dataclass(frozen=True)
class Outcome:
    """One tracked sequence.

    Attributes:
        category: object category.
        index: sequence index in the category's split.
        instance: object instance.
        variant: object variant.
        mode: retargeting mode.
        followed: the env reported success.
        reason: ``""`` when followed, else the builder's reason.
        joint_error: final |q - goal| of the moved joint, rad or m.
        keypoint_mm: mean keypoint error over the solved frames, mm.
        ms_per_frame: retargeting solve time per frame, ms.
        seconds: wall time of retargeting and tracking, s.
        cause: with ``--causes``, why a sequence that did not follow failed (:func:`cause_of`).
        attempts: retargetings tracked (more than 1 where the row's refinements were tried;
            ``ms_per_frame`` and ``seconds`` count them all).
    """

    category: str
    index: int
    instance: int
    variant: str
    mode: str
    followed: bool
    reason: str
    joint_error: float
    keypoint_mm: float
    ms_per_frame: float
    seconds: float
    cause: str = ""
    attempts: int = 1


def sequence_indices(n: int, count: int) -> list[int]:
    """``count`` indices evenly spaced over ``range(n)`` (all of them if ``count >= n``)."""
    if count >= n:
        return list(range(n))
    return sorted({round(float(x)) for x in np.linspace(0, n - 1, count)})


CAUSES: tuple[str, ...] = (
    "hand inside the part at reset",
    "fingers inside each other at reset",
    "part pushed the wrong way",
    "never gripped (no contact with the moved part)",
    "part ran past the goal",
    "wrist path (reference faster than the wrist can follow)",
    "lost contact mid-motion",
    "grip too weak (stalled short of the goal)",
)
"""Failure causes, in the order :func:`cause_of` tests them (the first that holds is named)."""
RESET_OVERLAP = 0.003
"""Overlap (m) at the env's reset above which the start counts as a collision."""
WRIST_LAG_STEPS = 3.0
"""Wrist-target lag (steps of full-action travel) that counts as a wrist-path failure."""


class StepLog:
    """``track_sequence(on_step=...)`` callback: per env step, the moved joint's value, the
    hand's contacts with the moved part, the deepest hand-object and hand-hand overlaps (m), and
    the wrist target (m, rad); and the env's per-step wrist limits."""

    def __init__(self) -> None:
        self.q: list[float] = []
        self.contacts: list[int] = []
        self.overlap: list[float] = []
        self.self_overlap: list[float] = []
        self.wrist_target: list[np.ndarray] = []
        self.wrist_step = np.array([0.01] * 3 + [0.05] * 3)  # the env's, read at the first step

    def __call__(self, env) -> None:
        u = env.unwrapped
        self.wrist_step = u.wrist_step
        d, s = u.data, u.scene
        parts, _ = s.contacts(d)
        overlap = self_overlap = 0.0
        for k in range(d.ncon):
            g1, g2 = d.contact.geom[k]
            h1, h2 = bool(s.hand_geom[g1]), bool(s.hand_geom[g2])
            dist = -float(d.contact.dist[k])
            if h1 and h2:
                self_overlap = max(self_overlap, dist)
            elif h1 != h2 and s.geom_part[g2 if h1 else g1] >= 0:
                overlap = max(overlap, dist)
        self.q.append(float(s.object_q(d)[u.joint]))
        self.contacts.append(int(np.count_nonzero(parts == u._moved_part)))
        self.overlap.append(overlap)
        self.self_overlap.append(self_overlap)
        self.wrist_target.append(u.wrist_target)


class FilmLog(StepLog):
    """A :class:`StepLog` that also renders the episode every ``every`` steps (``size`` px
    square, the camera on the object at the reset and the source's grasp point), for pictures
    of failures."""

    def __init__(self, grasp_point: np.ndarray, size: int = 220, every: int = 6) -> None:
        super().__init__()
        self.grasp_point = np.asarray(grasp_point, dtype=np.float64)
        self.size, self.every = int(size), int(every)
        self.frames: list[np.ndarray] = []
        self.steps: list[int] = []
        self._renderer = None
        self._camera = None

    def __call__(self, env) -> None:
        super().__call__(env)
        t = len(self.q) - 1
        if t % self.every:
            return
        from haoi_envs.render import SceneRenderer, look_at_camera

        u = env.unwrapped
        if self._renderer is None:
            self._renderer = SceneRenderer(u.model, self.size, self.size)
            lo, hi = u.obj.bounds(u.scene.object_q(u.data))  # the object and the grasp
            lo = np.minimum(np.asarray(lo), self.grasp_point - 0.06)
            hi = np.maximum(np.asarray(hi), self.grasp_point + 0.06)
            self._camera = look_at_camera(np.stack([lo, hi]), azimuth=145.0, elevation=-35.0,
                                          zoom=1.3)  # fmt: skip
        self.frames.append(self._renderer.render(u.data, self._camera))
        self.steps.append(t)

    def strip(self, title: str, subtitle: str, count: int = 5) -> np.ndarray:
        """(H, count W, 3) uint8: ``count`` frames evenly over the episode side by side, each
        labelled with its step and the moved joint's value, the title and subtitle below."""
        from PIL import Image, ImageDraw

        from haoi_envs.data.replay import draw_caption

        pick = np.unique(np.linspace(0, len(self.frames) - 1, count).round().astype(int))
        tiles = []
        for k in pick:
            img = Image.fromarray(self.frames[k])
            step = self.steps[k]
            ImageDraw.Draw(img).text(
                (4, 4), f"step {step}  q {self.q[step]:.2f}", fill=(200, 30, 30)
            )
            tiles.append(np.asarray(img))
        strip = np.concatenate(tiles, axis=1)[None]
        return draw_caption(strip, title, subtitle, font_fraction=0.018)[0]

    def close(self) -> None:
        """Frees the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def cause_of(log: StepLog, reference: np.ndarray, wrist_step: np.ndarray, start: float,
             goal: float, tolerance: float) -> str:  # fmt: skip
    """Why a tracked sequence did not follow: the first of :data:`CAUSES` that holds.

    Args:
        log: the episode's step log.
        reference: (R, nu) the expert's targets (the first 6: the wrist's).
        wrist_step: (6,) the env's per-step wrist limits, m and rad.
        start: the moved joint's start, rad or m.
        goal: its goal.
        tolerance: the task's tolerance.

    Returns:
        One of :data:`CAUSES`.
    """
    q, nc = np.asarray(log.q), np.asarray(log.contacts)
    sign, span = np.sign(goal - start), abs(goal - start)
    progress = (q - start) * sign / span
    R = len(reference)
    lag = max(
        float(np.abs((reference[min(t, R - 1), :6] - w) / wrist_step).max())
        for t, w in enumerate(log.wrist_target)
    )
    if log.overlap[0] > RESET_OVERLAP:
        return CAUSES[0]
    if log.self_overlap[0] > RESET_OVERLAP:
        return CAUSES[1]
    if progress.min() < -0.3 and progress[-1] < 0.3:
        return CAUSES[2]
    if nc[: max(3, R // 3)].mean() < 0.5 and progress.max() < 0.15:
        return CAUSES[3]
    if progress.max() > 1.0 + tolerance / span:
        return CAUSES[4]
    if lag > WRIST_LAG_STEPS and progress.max() < 0.9:
        return CAUSES[5]
    run = 0
    for t in range(min(len(nc), R)):
        run = run + 1 if nc[t] == 0 else 0
        if run >= 5 and progress[t] < 0.9:
            return CAUSES[6]
    return CAUSES[7]


def _close_films(logs: list[StepLog]) -> None:
    """Frees the renderers of an episode's film logs."""
    for log in logs:
        if isinstance(log, FilmLog):
            log.close()


def _save_picture(
    folder: str, category: str, label: str, cause: str, index: int, log: FilmLog, text: str
) -> None:
    """Writes one failure's strip (atomically) as ``<category>_<row>_<cause>.png``."""
    import io

    from PIL import Image

    from haoi_envs.atomic import atomic_write_bytes

    def slug(text: str) -> str:
        return "_".join("".join(ch if ch.isalnum() else " " for ch in text).split())

    buf = io.BytesIO()
    title = f"{category} #{index}, {label}: {cause}"
    Image.fromarray(log.strip(title, text)).save(buf, format="PNG")
    os.makedirs(folder, exist_ok=True)
    name = f"{category}_{slug(label)}_{slug(cause.split('(')[0])}.png"
    atomic_write_bytes(os.path.join(folder, name), buf.getvalue())


def trackable(record: dict) -> bool:
    """Whether the env accepts the sequence's task: its goal farther than the task tolerance
    from its start (``ManipulationTask`` refuses the others; the builder rejects them)."""
    from haoi_envs.envs.manipulation_task import SUCCESS_TOLERANCE
    from haoi_envs.objects import make_object

    key = (str(record["category"]), int(record["instance"]), str(record["variant"]))
    if key not in _JOINT_TYPES:
        _JOINT_TYPES[key] = make_object(key[0], key[1], variant=key[2] or None).joint_type
    j = int(record["joint"])
    distance = abs(float(record["goal"][j]) - float(record["start"][j]))
    return distance > SUCCESS_TOLERANCE[_JOINT_TYPES[key]]


_JOINT_TYPES: dict[tuple[str, int, str], str] = {}


def row_settings(
    modes: list[str], overshoots: list[float], refines: list[int] | None = None
) -> list[tuple[str, str, float, int]]:
    """(row label, retargeting mode, expert overshoot, refinements) of every row: each mode
    with each overshoot (``DemoBuildConfig.overshoot``) and each count of refinements
    (``DemoBuildConfig.refine``; only the ``"object"`` mode has any, the others get one row at
    0), labelled by the mode, ``", overshoot <x>"`` where it is not the default and
    ``", refined <k>"`` where refinements are tried; in the order given (the first row is the
    baseline)."""
    from robots.demos.config import DemoBuildConfig

    default = DemoBuildConfig.__dataclass_fields__["overshoot"].default
    rows = []
    for m in modes:
        for o in overshoots:
            for r in dict.fromkeys(k if m == "object" else 0 for k in (refines or [0])):
                label = m + ("" if o == default else f", overshoot {o:g}")
                rows.append((label + (f", refined {r}" if r else ""), m, float(o), int(r)))
    return rows


def run(
    data: str,
    split: str,
    categories: list[str],
    per_category: int,
    modes: list[str],
    progress: bool = True,
    causes: bool = False,
    overshoots: list[float] | None = None,
    pictures: str | None = None,
    refines: list[int] | None = None,
) -> list[Outcome]:
    """Retargets and tracks the sequences of every category in every mode.

    Args:
        data: the HAOI-Lang dataset directory.
        split: the split the sequences come from.
        categories: object categories.
        per_category: sequences per category (evenly spaced).
        modes: retargeting modes (``robots.retarget.config.MODES``), all on the same sequences.
        overshoots: the expert's overshoots (``DemoBuildConfig.overshoot``), each with each
            mode (:func:`row_settings`; None: the default); an outcome's ``mode`` is its row's
            label.
        pictures: with ``causes``, a directory where the first failure of each category, row
            and cause is written as a PNG strip (``<category>_<row>_<cause>.png``).
        refines: counts of the physics-aware refinements (``DemoBuildConfig.refine``), each
            with each object-mode row (None: 0, none tried).
        progress: print one line per category and mode.
        causes: log every episode's steps and name the cause of each failure (slower).

    Returns:
        One outcome per (category, mode, sequence).
    """
    from haoi_envs.data import HaoiLangDataset
    from haoi_envs.envs.manipulation_task import SUCCESS_TOLERANCE
    from haoi_envs.errors import HaoiError
    from robots.demos.builder import track_refined
    from robots.demos.config import DemoBuildConfig
    from robots.retarget.object_scene import ObjectRetargeters

    out: list[Outcome] = []
    retargeters = ObjectRetargeters()
    default = DemoBuildConfig.__dataclass_fields__["overshoot"].default
    settings = row_settings(modes, [default] if overshoots is None else overshoots, refines)
    pictured: set[tuple[str, str, str]] = set()
    for c in categories:
        ds = HaoiLangDataset(data, split, categories=[c], verify=False)
        eligible = [i for i in range(len(ds)) if trackable(ds.raw(i))]
        idx = [eligible[k] for k in sequence_indices(len(eligible), per_category)]
        records = [ds.raw(i) for i in idx]
        if progress and len(eligible) < len(ds):
            print(
                f"  {c:<11} {len(ds) - len(eligible)} of {len(ds)} sequences skipped: their goal "
                "is within the task tolerance of their start (the env refuses them)"
            )
        ds.close()
        configs = {}
        for label, mode, overshoot, refine in settings:
            configs[label] = DemoBuildConfig(
                data=data, out=os.devnull, categories=(c,), split=split, overshoot=overshoot,
                retarget_mode=mode, refine=refine,
            )  # fmt: skip
        seconds_of = dict.fromkeys(configs, 0.0)
        # Every row on a sequence before the next sequence: the rows' times are paired, so a
        # machine whose speed drifts over minutes (a shared one) biases no row.
        for i, rec in zip(idx, records, strict=True):
            for label, *_ in settings:
                config = configs[label]
                seq = {"category": c, "index": i, "instance": int(rec["instance"]),
                       "variant": str(rec["variant"]), "mode": label}  # fmt: skip
                t0 = time.perf_counter()
                logs: list[StepLog] = []

                def new_log(logs=logs, rec=rec) -> StepLog | None:
                    """A fresh step log for each attempt (the returned one's failure is named)."""
                    if not causes:
                        return None
                    logs.append(FilmLog(rec["grasp_point"]) if pictures else StepLog())
                    return logs[-1]

                try:
                    ep = track_refined(
                        rec, i, split, config, retargeters=retargeters, on_attempt=new_log
                    )
                except HaoiError as e:  # refused by the retargeter or the env: not followed
                    _close_films(logs)
                    nan = float("nan")
                    failed = Outcome(
                        **seq, followed=False, reason=f"error: {e}", joint_error=nan,
                        keypoint_mm=nan, ms_per_frame=nan, seconds=time.perf_counter() - t0,
                    )  # fmt: skip
                    out.append(failed)
                    seconds_of[label] += failed.seconds
                    continue
                seconds = time.perf_counter() - t0
                seconds_of[label] += seconds
                result = ep["result"]
                cause = ""
                log = ep["on_step"]
                if log is not None and not ep["spec"].kept:
                    j = int(rec["joint"])
                    cause = cause_of(
                        log, ep["reference"], log.wrist_step,
                        float(rec["start"][j]), float(rec["goal"][j]),
                        SUCCESS_TOLERANCE[_JOINT_TYPES[(c, int(rec["instance"]),
                                                        str(rec["variant"]))]],
                    )  # fmt: skip
                    if isinstance(log, FilmLog) and (c, label, cause) not in pictured:
                        pictured.add((c, label, cause))
                        _save_picture(pictures, c, label, cause, i, log, str(rec["instruction"]))
                _close_films(logs)
                out.append(
                    Outcome(
                        **seq,
                        followed=bool(ep["spec"].kept),
                        reason=str(ep["reason"]),
                        joint_error=float(ep["spec"].extra["joint_error"]),
                        keypoint_mm=1e3 * float(np.nanmean(result.valid_errors())),
                        ms_per_frame=float(ep["retarget_ms_per_frame"]),
                        seconds=seconds,
                        cause=cause,
                        attempts=int(ep["spec"].extra["attempts"]),
                    )
                )
        if progress:
            for label in configs:
                rows = [o for o in out if o.category == c and o.mode == label]
                k = sum(o.followed for o in rows)
                print(
                    f"  {c:<11} {label:<10} {k:>3}/{len(rows):<3} followed "
                    f"({seconds_of[label]:.1f} s)",
                    flush=True,
                )
    return out


def summarise(outcomes: list[Outcome], modes: list[str]) -> dict:
    """Per (mode, category) and per mode over all categories: counts, Wilson interval, means.

    Returns:
        ``{mode: {category or "all": {n, followed, rate, low, high, keypoint_mm, ms_per_frame,
        seconds}}}``.
    """
    table: dict = {}
    for mode in modes:
        rows = [o for o in outcomes if o.mode == mode]
        cats = sorted({o.category for o in rows}, key=CATEGORIES.index)
        table[mode] = {}
        for c in [*cats, "all"]:
            sel = rows if c == "all" else [o for o in rows if o.category == c]
            n, k = len(sel), sum(o.followed for o in sel)
            lo, hi = wilson(k, n)
            table[mode][c] = {
                "n": n,
                "followed": k,
                "rate": k / n if n else float("nan"),
                "low": lo,
                "high": hi,
                "keypoint_mm": float(np.nanmean([o.keypoint_mm for o in sel])),
                "ms_per_frame": float(np.nanmean([o.ms_per_frame for o in sel])),
                "seconds": float(np.mean([o.seconds for o in sel])),
            }
    return table


def format_table(table: dict, modes: list[str]) -> str:
    """The summary as a Markdown table, one row per category and mode, baseline mode first."""
    lines = [
        "| category | mode | followed | rate [95% CI] | keypoint error (mm) | ms/frame | "
        "s/sequence |",
        "|---|---|---|---|---|---|---|",
    ]
    base = modes[0]
    cats = list(table[base])
    for c in cats:
        for mode in modes:
            r = table[mode][c]
            ratio = ""
            if mode != base:
                b = table[base][c]
                ratio = f" ({r['ms_per_frame'] / b['ms_per_frame']:.2f}x)"
            lines.append(
                f"| {c} | {mode} | {r['followed']}/{r['n']} | {r['rate']:.2f} "
                f"[{r['low']:.2f}, {r['high']:.2f}] | {r['keypoint_mm']:.2f} | "
                f"{r['ms_per_frame']:.3f}{ratio} | {r['seconds']:.3f} |"
            )
    return "\n".join(lines)


def main() -> None:
    from robots.retarget.config import MODES

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--data", default="data/haoi-lang", help="HAOI-Lang dataset directory (the README's build)"
    )
    parser.add_argument("--split", default="test", choices=("train", "val", "test"))
    parser.add_argument(
        "--categories", nargs="+", default=list(CATEGORIES), choices=CATEGORIES, metavar="CAT"
    )
    parser.add_argument("--per-category", type=int, default=30, help="sequences per category")
    parser.add_argument(
        "--mode",
        nargs="+",
        default=["keypoints", "object"],
        choices=MODES,
        help="retargeting modes, all on the same sequences; the first is the baseline row",
    )
    parser.add_argument(
        "--overshoot",
        nargs="+",
        type=float,
        default=None,
        help="the tracking expert's overshoot past the goal (fraction of the task's motion; "
        "DemoBuildConfig.overshoot), each with each mode, in the order given (default: the "
        "builder's)",
    )
    parser.add_argument(
        "--refine",
        nargs="+",
        type=int,
        default=None,
        help="counts of the physics-aware refinements tried on a sequence the physics lost "
        "(DemoBuildConfig.refine), each with each object-mode row (default: 0 and the "
        "builder's default)",
    )
    parser.add_argument(
        "--pictures",
        default=None,
        metavar="DIR",
        help="with --causes: write the first failure of each category, row and cause as a PNG "
        "strip here",
    )
    parser.add_argument("--json", default=None, help="write the outcomes and summary here")
    parser.add_argument(
        "--causes",
        action="store_true",
        help="instrument every episode and print the failures' breakdown by cause (slower)",
    )
    args = parser.parse_args()
    if args.pictures and not args.causes:
        parser.error("--pictures needs --causes (the pictures are of the failures' causes)")
    overshoots = None if args.overshoot is None else list(dict.fromkeys(args.overshoot))
    if overshoots is not None and min(overshoots) < 0:
        parser.error(f"--overshoot takes values >= 0, got {min(overshoots)}")
    retarget_modes = list(dict.fromkeys(args.mode))
    from robots.demos.config import DEFAULT_REFINE, DemoBuildConfig

    refines = list(dict.fromkeys(args.refine or [0, DEFAULT_REFINE]))
    default = DemoBuildConfig.__dataclass_fields__["overshoot"].default
    modes = [r[0] for r in row_settings(retarget_modes, overshoots or [default], refines)]
    print(
        f"bench_transfer: {args.per_category} {args.split} sequences per category of "
        f"{args.data}, rows {modes} (baseline {modes[0]}), one process"
    )
    t0 = time.perf_counter()
    outcomes = run(
        args.data, args.split, args.categories, args.per_category, retarget_modes,
        causes=args.causes, overshoots=overshoots, pictures=args.pictures, refines=refines,
    )  # fmt: skip
    table = summarise(outcomes, modes)
    print()
    print(format_table(table, modes))
    print(f"\ntarget: >= {TARGET_FOLLOWED} followed in every category")
    for mode in modes:
        cats = [c for c in table[mode] if c != "all"]
        missed = [c for c in cats if table[mode][c]["rate"] < TARGET_FOLLOWED]
        print(
            f"  {mode}: "
            + ("PASS" if not missed else f"missed in {', '.join(missed)}")
            + f"; all {table[mode]['all']['followed']}/{table[mode]['all']['n']}"
        )
    if args.causes:
        print("\nfailures by cause (the first that holds, in this order)")
        for mode in modes:
            fails = [o for o in outcomes if o.mode == mode and not o.followed]
            print(f"  {mode}: {len(fails)} failures")
            for cause in [*CAUSES, ""]:
                sel = [o for o in fails if o.cause == cause]
                if sel:
                    per = ", ".join(
                        f"{c} {n}" for c in CATEGORIES if (n := sum(o.category == c for o in sel))
                    )
                    print(f"    {len(sel):>3} {cause or 'refused (error)'}: {per}")
    print(f"total {time.perf_counter() - t0:.1f} s")
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "args": vars(args),
            "summary": table,
            "outcomes": [asdict(o) for o in outcomes],
        }
        path.write_text(json.dumps(payload, indent=1))
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
