"""``haoi demos build``: retarget dataset sequences, track them with physics, keep the followed.

Per sequence (``HaoiLangDataset(data, split, categories=[category])[index]``, or the index-th
file of a category in ``--generated GENDIR``: :mod:`robots.demos.generated`): retarget the
MANO-like frames to the ShadowHand in the object's frame (scale 1, with the object in the IK
model, as ``robots.replay.physics_replay``), restart the ``haoi_envs/<Category>-Shadow-v0``
episode at the sequence's start (object joints, goal, the first retargeted hand frame), and step
it with the tracking expert: at step t, ``env.tracking_action(reference[min(t, R - 1)])`` where
``reference`` are the retargeted frames resampled to the env's control rate (one frame per env
step, at the sequence's own speed) as actuator targets, held for ``hold_steps`` after the last
frame. The episode ends at the env's ``success`` (the instructed joint target reached; a kept
demo) or when the steps run out (rejected).

Each sequence's outcome is written atomically to ``DEMOS/parts/...`` so a killed build resumes
where it stopped; the Minari datasets are then assembled from the parts.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from haoi_envs import demo_format as fmt
from haoi_envs.atomic import atomic_savez, atomic_write_text
from haoi_envs.cli.outputs import make_dirs
from haoi_envs.envs.registration import env_id as make_env_id
from haoi_envs.errors import HaoiError
from robots.demos.config import DemoBuildConfig
from robots.demos.expert import overshoot_tail, reference_targets

if TYPE_CHECKING:
    from robots.demos.refinement import Refinement


@dataclass(frozen=True)
class BuildSummary:
    """What a build did.

    Attributes:
        processed: sequences tracked in this run, per category.
        skipped: sequences already done by an earlier run (resumed), per category.
        kept: kept demos (all runs), per category.
        total: sequences attempted (all runs), per category.
        seconds: wall time of this run, s.
        datasets: the Minari dataset directory per category.
        refined: kept demos that only a refinement (:mod:`robots.demos.refinement`) made
            follow, per category (all runs).
    """

    processed: dict[str, int]
    skipped: dict[str, int]
    kept: dict[str, int]
    total: dict[str, int]
    seconds: float
    datasets: dict[str, str]
    refined: dict[str, int] = field(default_factory=dict)

    @property
    def demos_per_minute(self) -> float:
        """Sequences tracked per minute of wall time in this run (kept or not)."""
        n = sum(self.processed.values())
        return 60.0 * n / self.seconds if self.seconds > 0 else 0.0

    @property
    def kept_per_minute(self) -> float:
        """Kept demos per minute of wall time in this run (estimated from the kept fraction)."""
        return self.demos_per_minute * self.kept_fraction_all()

    def kept_fraction(self, category: str) -> float:
        """Kept / attempted of a category (all runs)."""
        t = self.total.get(category, 0)
        return self.kept.get(category, 0) / t if t else 0.0

    def kept_fraction_all(self) -> float:
        """Kept / attempted over every category."""
        t = sum(self.total.values())
        return sum(self.kept.values()) / t if t else 0.0

    def lines(self) -> list[str]:
        """A report for a terminal."""
        out = [
            f"tracked {sum(self.processed.values())} sequences in {self.seconds:.1f} s "
            f"({self.demos_per_minute:.1f} sequences/min, {self.kept_per_minute:.1f} kept "
            f"demos/min); {sum(self.skipped.values())} already done"
        ]
        for c in sorted(self.total):
            out.append(
                f"  {c:<11} kept {self.kept[c]:>5} of {self.total[c]:>5} "
                f"({100 * self.kept_fraction(c):.1f}%; {self.refined.get(c, 0)} refined) -> "
                f"{self.datasets[c]}"
            )
        return out


def part_path(root: str | os.PathLike, split: str, category: str, index: int) -> Path:
    """``DEMOS/parts/<split>/<category>/<index>.npz``: one sequence's outcome."""
    return Path(root) / fmt.PARTS_DIR / split / category / f"{index:06d}.npz"


_OBS_PREFIX = "observations."
"""Part-file member prefix of each key of dict (``"state+points"``) observations."""


def _save_npz_atomic(path: Path, **arrays) -> None:
    obs = arrays.get("observations")
    if isinstance(obs, dict):  # one member per key: observations.state, observations.points ...
        arrays = {k: v for k, v in arrays.items() if k != "observations"}
        arrays.update({_OBS_PREFIX + k: v for k, v in obs.items()})
    make_dirs(path.parent)
    atomic_savez(path, arrays)


def _load_part(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    keys = [k for k in d if k.startswith(_OBS_PREFIX)]
    if keys:
        d["observations"] = {k[len(_OBS_PREFIX) :]: d.pop(k) for k in keys}
    d["spec"] = fmt.EpisodeSpec.from_json(str(d.pop("spec_json")))
    return d


def stack_observations(observations: list) -> np.ndarray | dict[str, np.ndarray]:
    """An episode's observations stacked: (T + 1, D) float64, or for dict observations
    (``obs_mode="state+points"``) a dict of (T + 1, ...) arrays per key, each of its dtype."""
    if observations and isinstance(observations[0], dict):
        return {k: np.stack([o[k] for o in observations]) for k in observations[0]}
    return np.asarray(observations, np.float64)


_RETARGETERS = None  # robots.retarget.object_scene.ObjectRetargeters, made on first use
PART_ARRAYS = ("observations", "actions", "rewards", "terminations", "truncations", "reference")
"""The episode arrays a kept sequence's part file stores (beside its spec)."""
_NO_LIMIT = 1_000_000


def episode_spec(
    record: dict, index: int, split: str, config: DemoBuildConfig, hand_qpos: np.ndarray
) -> fmt.EpisodeSpec:
    """The ShadowHand episode of a source sequence: its object, joint, task, start and goal, the
    hand at its first retargeted configuration ``hand_qpos`` (30,), terminating on success.
    Its ``max_steps`` is unbounded: :func:`track_sequence` (and ``haoi replay --policy``) set
    it from the reference's length plus ``config.hold_steps``."""
    category, instance = str(record["category"]), int(record["instance"])
    joint = int(record["joint"])
    start = np.asarray(record["start"], np.float64)
    goal = np.asarray(record["goal"], np.float64)
    kwargs = {
        "instance": instance, "variant": str(record["variant"]), "task": str(record["task"]),
        "target": float(goal[joint]), "joint": joint, **config.env_obs_kwargs(),
        "terminate_on_success": True,
    }  # fmt: skip
    return fmt.EpisodeSpec(
        env_id=make_env_id(category, "Shadow"), env_kwargs=kwargs, start=tuple(start.tolist()),
        goal=tuple(goal.tolist()), hand_qpos=tuple(np.asarray(hand_qpos).tolist()),
        instruction=str(record["instruction"]), source_index=int(index), split=split,
        category=category, max_steps=_NO_LIMIT,
    )  # fmt: skip


def expert_reference(
    env, qpos: np.ndarray, timestep: float, spec: fmt.EpisodeSpec, config: DemoBuildConfig
) -> np.ndarray:
    """The tracking expert's per-step actuator targets for an episode's retargeted frames:
    :func:`~robots.demos.expert.reference_targets` with ``config.squeeze``, then the
    :func:`~robots.demos.expert.overshoot_tail` of ``config.overshoot`` for the episode's task.

    Args:
        env: the unwrapped ShadowHand env of ``spec``.
        qpos: (T, nh) retargeted frames, m and rad.
        timestep: seconds between frames.
        spec: the episode (its joint, start and goal).
        config: build settings.

    Returns:
        (R, nu) targets, m and rad.
    """
    ref = reference_targets(env, qpos, timestep, config.squeeze)
    j = int(spec.env_kwargs.get("joint", 0))
    return overshoot_tail(env, ref, j, float(spec.start[j]), float(spec.goal[j]), config.overshoot)


def track_sequence(
    record: dict,
    index: int,
    split: str,
    config: DemoBuildConfig,
    retargeter=None,
    on_step: Callable | None = None,
    env_kwargs: dict | None = None,
) -> dict:
    """Retargets one dataset sequence and tracks it in the ShadowHand env.

    Args:
        record: the sequence (``HaoiLangDataset.raw``).
        index: its index in ``HaoiLangDataset(data, split, categories=[category])``.
        split: its split.
        config: build settings (``squeeze``, ``hold_steps``, ``obs_mode``, ``retarget_mode``).
        retargeter: anything with :meth:`~robots.retarget.Retargeter.retarget_mano` that
            retargets in the object's scene (a ``Retargeter`` with the object in its model, or
            a ``robots.retarget.object_scene.BoundRetargeter``), used as given with
            ``config.squeeze``; ``None``: one of ``config.retarget_mode`` is built (cached per
            object in this process), bound to the record's object joint values, and the
            squeeze is the mode's (:func:`~robots.demos.config.tracking_squeeze`).
        on_step: called with the env after the reset and after every step (to render it).
        env_kwargs: extra ``gymnasium.make`` arguments (``render_mode`` ...), not recorded.

    Returns:
        ``spec`` (:class:`~haoi_envs.demo_format.EpisodeSpec`, ``kept`` set) and, always,
        ``observations`` (T + 1, D) (``obs_mode="state+points"``: a dict of arrays,
        :func:`stack_observations`), ``actions`` (T, A) (the expert's; with ``config.noise``
        the env executed them with noise added), ``rewards``, ``terminations``,
        ``truncations`` (T,), ``reference`` (R, nu), ``reason`` (``""`` when kept) and the
        retargeting ``result``.
    """
    if retargeter is None:
        retargeter, config = _bound_retargeter(record, config)
    f64 = {k: np.asarray(record[k], dtype=np.float64) for k in ("hand_rot", "hand_pose")}
    result = retargeter.retarget_mano(
        f64["hand_rot"], f64["hand_pose"], np.asarray(record["hand_trans"], np.float64),
        np.asarray(record["hand_shape"], np.float64),
    )  # fmt: skip
    spec = episode_spec(record, index, split, config, result.qpos[0])
    env = fmt.make_env(
        spec, **(env_kwargs or {})
    )  # the step budget (known once the reference is) is counted here
    try:
        u = env.unwrapped
        ref = expert_reference(u, result.qpos, float(record["timestep"]), spec, config)
        spec = spec.replace(max_steps=len(ref) + config.hold_steps)
        obs, _ = fmt.reset_to(env, spec, seed=0)
        if on_step is not None:
            on_step(env)
        observations, actions, rewards, terms, truncs = [obs], [], [], [], []
        success, t = False, 0
        rng = np.random.default_rng(index) if config.noise > 0 else None
        low, high = env.action_space.low, env.action_space.high
        while True:
            a = u.tracking_action(ref[min(t, len(ref) - 1)])
            run = (
                a
                if rng is None
                else np.clip(a + config.noise * rng.standard_normal(a.shape), low, high)
            )
            obs, r, term, trunc, info = env.step(run)
            if on_step is not None:
                on_step(env)
            observations.append(obs)
            actions.append(a)
            rewards.append(r)
            terms.append(term)
            truncs.append(trunc)
            t += 1
            success = success or bool(info["success"])
            if not term and t >= spec.max_steps:
                trunc = truncs[-1] = True
            if term or trunc:
                break
    finally:
        env.close()
    reason = "" if success else ("diverged" if info.get("diverged") else "goal_not_reached")
    extra: dict[str, Any] = {"joint_error": float(info["joint_error"])}
    if "source_file" in record:
        extra["source_file"] = str(record["source_file"])
    return {
        "spec": spec.replace(kept=success, extra=extra),
        "observations": stack_observations(observations),
        "actions": np.asarray(actions, np.float32),
        "rewards": np.asarray(rewards, np.float64),
        "terminations": np.asarray(terms, bool),
        "truncations": np.asarray(truncs, bool),
        "reference": ref,
        "reason": reason,
        "result": result,
    }


def _bound_retargeter(
    record: dict,
    config: DemoBuildConfig,
    retargeters: Any = None,
    refinement: Refinement | None = None,
) -> tuple[Any, DemoBuildConfig]:
    """The retargeter of ``config.retarget_mode`` (with a refinement's settings) for a record's
    object, bound to its joint values, and the tracking settings with the mode's squeeze.

    Args:
        record: the sequence.
        config: build settings.
        retargeters: a ``robots.retarget.object_scene.ObjectRetargeters`` (None: this
            process's own cache).
        refinement: other settings of the object mode (None: the build's own).
    """
    global _RETARGETERS
    from robots.retarget.object_scene import BoundRetargeter, ObjectRetargeters

    if retargeters is None:
        if _RETARGETERS is None:
            _RETARGETERS = ObjectRetargeters()
        retargeters = _RETARGETERS
    category, mode = str(record["category"]), config.retarget_mode
    overrides = () if refinement is None else refinement.overrides
    rt = retargeters.get(category, int(record["instance"]), str(record["variant"]), mode, overrides)
    return BoundRetargeter.for_record(rt, record), retargeters.demo_config(config, category, mode)


def track_refined(
    record: dict,
    index: int,
    split: str,
    config: DemoBuildConfig,
    retargeters: Any = None,
    on_attempt: Callable[[], Callable | None] | None = None,
    env_kwargs: dict | None = None,
) -> dict:
    """:func:`track_sequence` with the physics-aware refinement: the sequence is retargeted
    and tracked with the build's settings, then, while the object did not follow, with each of
    ``config.refine`` alternatives (:func:`robots.demos.refinement.refinements_for`) in turn.

    Args:
        record, index, split, config, env_kwargs: as :func:`track_sequence`.
        retargeters: a ``robots.retarget.object_scene.ObjectRetargeters`` to take the
            retargeters from (None: this process's own cache).
        on_attempt: called before each attempt; returns that attempt's ``on_step`` callback
            (:func:`track_sequence`), e.g. a fresh recorder.

    Returns:
        The first attempt whose object followed (else the last one tracked), as
        :func:`track_sequence` returns it, with ``spec.extra["attempts"]`` (how many were
        tracked), for a refined one ``spec.extra["refinement"]`` (its name),
        ``retarget_ms_per_frame`` (the retargeting time per frame of all the tracked attempts
        together, ms) and ``on_step`` (the callback ``on_attempt`` gave for the returned
        attempt, or None).

    Raises:
        HaoiError: the build's own settings refused the sequence (a refinement refused is
            skipped).
    """
    from robots.demos.refinement import refinements_for

    tries = refinements_for(config.retarget_mode, config.refine)
    ep: dict = {}
    ms, tracked = 0.0, 0
    for refinement in tries:
        step = on_attempt() if on_attempt is not None else None
        retargeter, cfg = _bound_retargeter(record, config, retargeters, refinement)
        try:
            attempt = track_sequence(
                record, index, split, cfg, retargeter=retargeter, on_step=step,
                env_kwargs=env_kwargs,
            )  # fmt: skip
        except HaoiError:
            if not ep:  # the build's own settings refused: the sequence is refused
                raise
            continue  # a refinement the retargeter or the env refuses: the next one
        ep, tracked = attempt, tracked + 1
        ms += float(ep["result"].ms_per_frame)
        ep["spec"].extra["attempts"] = tracked
        if refinement is not None:
            ep["spec"].extra["refinement"] = refinement.name
        ep["retarget_ms_per_frame"] = ms
        ep["on_step"] = step
        if ep["spec"].kept:
            break
    return ep


def _work(job: tuple) -> tuple[str, int, bool]:
    """Worker: tracks one sequence and writes its part file; returns (category, index, kept)."""
    data, split, category, index, config, out = job
    ds = _dataset(data, split, category, config.generated)
    try:
        ep = track_refined(ds.raw(index), index, split, config)
    except HaoiError as e:  # a sequence the env or the retargeter refuses: a rejected attempt
        spec = fmt.EpisodeSpec(
            env_id=make_env_id(category, "Shadow"), env_kwargs={}, start=(), goal=(),
            hand_qpos=(), instruction="", source_index=index, split=split, category=category,
            max_steps=0, kept=False, extra={"error": str(e)},
        )  # fmt: skip
        _save_npz_atomic(part_path(out, split, category, index), spec_json=spec.to_json())
        return category, index, False
    arrays = {k: ep[k] for k in PART_ARRAYS}
    if not ep["spec"].kept:  # keep only what resuming and the episodes file need
        arrays = {}
    _save_npz_atomic(
        part_path(out, split, category, index), spec_json=ep["spec"].to_json(), **arrays
    )
    return category, index, ep["spec"].kept


_DATASETS: dict = {}


def _dataset(data: str, split: str, category: str, generated: str | None = None):
    """The source sequences of a category: the dataset split's, or ``generated``'s files."""
    from haoi_envs.data.dataset import HaoiLangDataset
    from robots.demos.generated import GeneratedSource

    key = (data, split, category, generated)
    if key not in _DATASETS:
        if generated is not None:
            _DATASETS[key] = GeneratedSource(generated, category)
        else:
            _DATASETS[key] = HaoiLangDataset(data, split=split, categories=[category], verify=False)
    return _DATASETS[key]


def sequence_indices(config: DemoBuildConfig, category: str) -> list[int]:
    """The indices (in ``HaoiLangDataset(data, split, categories=[category])``) a build tracks:
    all, or ``limit`` of them evenly spaced over the split (so every instance is represented)."""
    n = len(_dataset(config.data, config.split, category, config.generated))
    if config.limit is None or config.limit >= n:
        return list(range(n))
    return sorted({round(float(x)) for x in np.linspace(0, n - 1, config.limit)})


def _close_sources() -> None:
    """Forgets the open sources (a new build reads its sources afresh; workers open their own,
    so no HDF5 handle crosses a fork)."""
    for ds in _DATASETS.values():
        ds.close()
    _DATASETS.clear()


def _jobs(config: DemoBuildConfig) -> tuple[list[tuple], dict[str, int], dict[str, list[int]]]:
    _close_sources()
    jobs, skipped, counts = [], {}, {}
    for c in config.categories:
        counts[c] = sequence_indices(config, c)
        skipped[c] = 0
        for i in counts[c]:
            if part_path(config.out, config.split, c, i).is_file():
                skipped[c] += 1
            else:
                jobs.append((config.data, config.split, c, i, config, config.out))
    _close_sources()
    return jobs, skipped, counts


def _one_thread() -> None:
    """A worker's initializer: torch (and its OpenMP and MKL) on one thread."""
    import torch

    torch.set_num_threads(1)


def _run(jobs: list[tuple], workers: int) -> Iterator[tuple[str, int, bool]]:
    if workers == 1 or len(jobs) <= 1:
        for j in jobs:
            yield _work(j)
        return
    import multiprocessing as mp

    # A parent that has run torch (the language model generating the sequences, say) holds an
    # OpenMP thread pool that a forked child inherits without its threads: a child entering a
    # parallel region would hang, so each child computes on one thread.
    with mp.get_context("fork").Pool(workers, initializer=_one_thread) as pool:
        yield from pool.imap_unordered(_work, jobs, chunksize=1)


def _obs_mode(config: dict) -> tuple[str, int]:
    """(mode, points N; 0 for ``"state"``) of a build config's JSON dict."""
    mode = str(config.get("obs_mode", "state"))
    return mode, int(config.get("num_points", 0)) if mode == "state+points" else 0


def _check_root_mode(config: DemoBuildConfig, path: Path) -> None:
    """Refuses resuming a split of a demos root whose sequences were tracked in another
    observation mode or with another count of refinements (its ``build_config.json``).

    Raises:
        DemoFormatError: the modes or the refinements differ (both named).
    """
    import json

    from haoi_envs.envs.env_observation import describe_obs_mode

    if not path.is_file():
        return
    saved = json.loads(path.read_text())
    have, want = _obs_mode(saved), _obs_mode(config.to_dict())
    if have != want:
        raise fmt.DemoFormatError(
            f"the {config.split!r} demos in {config.out!r} were built with obs_mode "
            f"{describe_obs_mode(*have)}, not {describe_obs_mode(*want)}: build with the same "
            "--obs-mode and --num-points or give another --out"
        )

    def refined(cfg: dict) -> int:
        """Refinements a build tries: only the object mode has any; a root from before the
        refinement saved no count and tried none."""
        return int(cfg.get("refine", 0)) if cfg.get("retarget_mode") == "object" else 0

    have_r, want_r = refined(saved), refined(config.to_dict())
    if have_r != want_r:
        raise fmt.DemoFormatError(
            f"the {config.split!r} demos in {config.out!r} were built with {have_r} "
            f"refinements, not {want_r}: resuming would mix the two (the sequences already "
            f"tracked keep theirs); build with --refine {have_r} in the object mode or give "
            "another --out"
        )


def assemble(
    config: DemoBuildConfig, category: str, indices: list[int]
) -> tuple[int, int, str, int]:
    """Writes the episodes file and the Minari dataset of a category from its part files.

    Returns:
        (kept, attempted, dataset directory, kept after a refinement).
    """
    import gymnasium as gym

    import haoi_envs  # noqa: F401
    from robots.demos.minari_writer import write_minari

    episodes, specs = [], []
    for i in indices:
        p = part_path(config.out, config.split, category, i)
        if not p.is_file():
            continue
        d = _load_part(p)
        specs.append(d["spec"])
        if d["spec"].kept:
            episodes.append(d)
    path = fmt.episodes_file(config.out, config.split, category)
    make_dirs(path.parent)
    atomic_write_text(path, "".join(s.to_json() + "\n" for s in specs))
    eid = make_env_id(category, "Shadow")
    env = gym.make(eid, **config.env_obs_kwargs())
    try:
        ds = write_minari(
            config.out, config.split, category, eid, episodes, env.observation_space,
            env.action_space, config.to_json(),
        )  # fmt: skip
    finally:
        env.close()
    refined = sum(int(e["spec"].extra.get("attempts", 1)) > 1 for e in episodes)
    return len(episodes), len(specs), os.fspath(ds), refined


def build_demos(config: DemoBuildConfig, progress: bool = True) -> BuildSummary:
    """Builds (or resumes) the demonstrations of ``config``.

    Args:
        config: what to build.
        progress: show a tqdm progress bar.

    Returns:
        The summary (rates of this run, kept fractions of all runs).

    Raises:
        DemoFormatError: ``config.out``'s split was built in another observation mode.
    """
    from tqdm import tqdm

    make_dirs(config.out)
    cfg_path = Path(config.out) / config.split / "build_config.json"
    _check_root_mode(config, cfg_path)
    make_dirs(cfg_path.parent)
    atomic_write_text(cfg_path, config.to_json())
    t0 = time.perf_counter()
    jobs, skipped, counts = _jobs(config)
    processed = dict.fromkeys(config.categories, 0)
    kept_now = 0
    bar = tqdm(total=len(jobs), desc="demos", unit="seq", disable=not progress)
    try:
        for category, _, kept_one in _run(jobs, config.workers):
            processed[category] += 1
            kept_now += kept_one
            bar.update(1)
            bar.set_postfix(kept=kept_now)
    finally:
        bar.close()
    seconds = time.perf_counter() - t0
    kept, total, datasets, refined = {}, {}, {}, {}
    for c in config.categories:
        kept[c], total[c], datasets[c], refined[c] = assemble(config, c, counts[c])
    return BuildSummary(processed, skipped, kept, total, seconds, datasets, refined)
