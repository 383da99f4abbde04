"""``haoi eval generation``: the paper's Table 1 and Table 2 for one dataset, in one run.

Rows, all scored by the same frozen evaluator on the test split (instances never trained on):

* ``Real``: the real test motions (FID against as many real training motions, drawn anew each
  replication: the shift that held-out objects leave);
* one row per language-model run given (sampled decoding);
* ``Retrieval``: the nearest training motion of the same category by instruction;
* ``Regressor`` (generation): instruction + object joint -> trajectory, L2, trained here;
* ``Hold last frame`` (prediction, interpolation) and ``Linear fill`` (interpolation).

Each figure is the mean of ``replications`` replications (different sampling seeds, pair draws
and R-precision pools) with its 95% interval, 1.96 std / sqrt(n). FID uses the same number of
generated motions in every row (the test split, or ``sequences`` of it). The interaction and
penetration volumes (on ``geometry_sequences`` motions) and the physics success (on
``physics_sequences`` motions, against the real motion's final joint value) are computed in the
first replication (the slow part); their interval is over those motions.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from haoi_envs.constants import CATEGORIES
from policies.evaluator.errors import EvaluatorInputError
from policies.evaluator.metrics import (
    R_PRECISION_POOL,
    diversity_cosine,
    diversity_euclidean,
    fid,
    mean_interval,
    mm_dist,
    multimodality,
    r_precision,
)
from policies.evaluator.motions import MotionSet, motion_object
from policies.evaluator.rows import Completion, scored_frames

TASK_NAMES = ("generation", "prediction", "interpolation")
REAL = "Real"
RESULTS_FILE = "results.json"
TABLE_FILE = "table.md"
PLOT_FILE = "comparison.png"
VIDEO_FILE = "samples.mp4"
LM_VARIANTS: dict[str, tuple[bool, bool, bool]] = {
    "default": (True, True, False),
    "greedy": (True, True, True),
    "grammar only": (False, True, False),
    "wrist as decoded": (True, False, False),
    "raw": (False, False, False),
}
"""How a token-model row decodes: (the decoding rules, the wrist carried and completions joined,
greedy ids instead of sampled ones) by variant name (:attr:`ReportConfig.lm_variants`).
``default`` is what :meth:`~policies.lm.policy.TokenPolicy.propose` gives; ``greedy`` is the
same at temperature 0 (``propose(sampling=SamplingConfig(temperature=0))``: every replication
draws the same ids, so its MModality is 0 and its interval has width 0)."""


@dataclass(frozen=True)
class ReportConfig:
    """One evaluation run.

    Attributes:
        evaluator: the evaluator run (``haoi train evaluator``).
        data: the HAOI-Lang dataset (its train split builds the baselines, its test split is
            scored).
        out: the report directory.
        lm_runs: (row name, language-model run) pairs, one row each.
        tasks: tasks to score.
        replications: replications of every figure.
        sequences: test motions per replication (0: the whole test split).
        mmodality_texts: instructions of MModality.
        mmodality_samples: samples per instruction of MModality.
        geometry_sequences: motions (spread over categories) of the volumes.
        physics_sequences: generated motions (spread over categories, first replication)
            replayed with physics (generation; 0: skip).
        r_precision_pool: texts each motion is ranked against (32 in the protocol).
        video_sequences: test sequences (grid rows) of ``samples.mp4``, generation, first
            replication: Real and every row with hand parameters (0: no video).
        regressor_steps: training steps of the regressor baseline.
        seed: the base seed (replication r uses ``seed + r``).
        allow_other_dataset: score a dataset other than the evaluator's.
        device: ``"auto"``, ``"cpu"`` or ``"cuda"``.
        progress: show a progress bar.
        lm_variants: how each language-model run is decoded, one row per variant
            (:data:`LM_VARIANTS`): ``default`` (named ``NAME``) as
            :meth:`~policies.lm.policy.TokenPolicy.propose` decodes, with the instruction's
            decoding rules (:mod:`policies.lm.decode_rules`; a completion's <g> among its known
            frames') and the wrist carried with the part (:mod:`policies.lm.follow_part`;
            completions joined to their known frames, :mod:`policies.lm.join_known`);
            ``grammar only`` without the rules, ``wrist as decoded`` without the carrying and
            joining, ``raw`` without both, ``greedy`` as ``default`` at temperature 0 (named
            ``NAME, <variant>``).
    """

    evaluator: str
    data: str
    out: str
    lm_runs: tuple = ()
    tasks: tuple = TASK_NAMES
    replications: int = 20
    sequences: int = 0
    mmodality_texts: int = 30
    mmodality_samples: int = 10
    geometry_sequences: int = 35
    physics_sequences: int = 14
    regressor_steps: int = 1500
    r_precision_pool: int = R_PRECISION_POOL
    video_sequences: int = 4
    seed: int = 0
    allow_other_dataset: bool = False
    device: str = "auto"
    progress: bool = True
    lm_variants: tuple = ("default",)

    def __post_init__(self) -> None:
        from haoi_envs.errors import check_choice

        for v in self.lm_variants:
            check_choice("LM variant", v, tuple(LM_VARIANTS))
        if not self.lm_variants or len(set(self.lm_variants)) != len(self.lm_variants):
            raise EvaluatorInputError("lm_variants", "name each variant once, at least one")
        for t in self.tasks:
            check_choice("task", t, TASK_NAMES)
        for name in ("replications", "mmodality_samples", "r_precision_pool"):
            if int(getattr(self, name)) < (2 if name == "mmodality_samples" else 1):
                raise EvaluatorInputError(name, f"too small: {getattr(self, name)}")
        for name in (
            "sequences",
            "mmodality_texts",
            "geometry_sequences",
            "physics_sequences",
            "regressor_steps",
        ):
            if int(getattr(self, name)) < 0:
                raise EvaluatorInputError(name, f"must be >= 0, got {getattr(self, name)}")
        names = [n for n, _ in self.lm_runs]
        if len(set(names)) != len(names) or REAL in names:
            raise EvaluatorInputError("lm_runs", f"row names must be distinct and not {REAL!r}")


@dataclass
class _Acc:
    """Per-replication values of one row and task."""

    values: dict = field(default_factory=dict)

    def add(self, name: str, v: float) -> None:
        self.values.setdefault(name, []).append(float(v))

    def summary(self) -> dict:
        out = {}
        for k, vs in self.values.items():
            m, h = mean_interval(vs)
            out[k] = {"mean": m, "interval": h, "n": len(vs)}
        return out


def _pick_spread(motions: MotionSet, n: int, seed: int) -> np.ndarray:
    """Up to n indices spread evenly over categories (the remainder to the first ones)."""
    rng = np.random.default_rng(seed)
    cats = np.asarray(motions.category)
    present = [c for c in CATEGORIES if (cats == c).any()]
    base, extra = divmod(n, max(1, len(present)))
    out = []
    for k, c in enumerate(present):
        idx = np.flatnonzero(cats == c)
        out.extend(rng.choice(idx, min(base + (k < extra), len(idx)), replace=False).tolist())
    return np.asarray(sorted(out[:n]), dtype=np.int64)


def displacement(gen: MotionSet, real: MotionSet, frames: np.ndarray) -> dict:
    """ADE/FDE of keypoints and of the wrist on ``frames``, mm (mean over motions)."""
    d = np.linalg.norm(gen.keypoints[:, frames] - real.keypoints[:, frames], axis=-1)  # (S,F,21)
    return {
        "ade_mm": 1000 * float(d.mean()),
        "fde_mm": 1000 * float(d[:, -1].mean()),
        "wrist_ade_mm": 1000 * float(d[:, :, 0].mean()),
        "wrist_fde_mm": 1000 * float(d[:, -1, 0].mean()),
    }


def codebook_coverage(tokens: np.ndarray, codebook_size: int) -> float:
    """Mean over token columns of the fraction of codebook entries used (CUC)."""
    cols = tokens.reshape(-1, tokens.shape[-1])
    return float(
        np.mean([len(np.unique(cols[:, c])) / codebook_size for c in range(cols.shape[1])])
    )


class Volumes:
    """Interaction and penetration volumes of motions (hand mesh from their parameters)."""

    def __init__(self):
        from haoi_envs.hand import ManoLikeHand

        self.hand = ManoLikeHand()

    def __call__(self, motions: MotionSet, idx: np.ndarray) -> tuple[list, list]:
        """Per motion of ``idx``: (interaction volumes, penetration volumes), cm^3."""
        import torch

        from policies.evaluator.geometry import interaction_volume_cm3, penetration_volume_cm3

        iv, pen = [], []
        for i in idx:
            obj = motion_object(tuple(motions.object_keys[i]))
            j = int(motions.joint[i])
            rot, pose, trans, shape = motions.hand_params(i)
            with torch.no_grad():
                v = self.hand(
                    torch.from_numpy(rot),
                    torch.from_numpy(pose),
                    torch.from_numpy(trans),
                    torch.from_numpy(shape)[None].expand(motions.num_frames, 10),
                ).vertices.numpy()
            q = np.repeat(motions.start[i, : obj.num_joints][None], motions.num_frames, 0)
            q[:, j] = q[:, j] + motions.joint_delta[i]
            lo, hi = obj.joint_ranges[j]
            q[:, j] = np.clip(q[:, j], lo, hi)
            iv.append(interaction_volume_cm3(obj, v, q))
            pen.append(penetration_volume_cm3(obj, v, q))
        return iv, pen


def run_report(cfg: ReportConfig) -> dict:
    """Runs the evaluation and writes ``table.md``, ``results.json`` and ``comparison.png``.

    Returns:
        The results (what ``results.json`` holds).

    Raises:
        EvaluatorInputError: a split too small for the R-precision pool, bad arguments.
        EvaluatorCheckpointError: an evaluator of another dataset, an unusable run.
        LMCheckpointError: an unusable language-model run, or one on another keyframe rule.
    """
    from policies.evaluator.baselines import RegressorBaseline, RegressorConfig, Retrieval
    from policies.evaluator.checkpoint import check_dataset, load_evaluator
    from policies.evaluator.features import FeatureExtractor
    from policies.evaluator.motions import load_motions
    from policies.evaluator.rows import HoldRow, LinearRow, RegressorRow, RetrievalRow
    from policies.lm.config import LMConfig
    from policies.lm.text_encoder import SentenceEncoder
    from policies.tokenizer.trainer import pick_device

    t_start = time.perf_counter()
    if os.path.exists(cfg.out) and not os.path.isdir(cfg.out):
        raise EvaluatorInputError("out", f"{cfg.out!r} exists and is not a directory")
    device = pick_device(cfg.device)
    evaluator, ev_state = load_evaluator(cfg.evaluator, device)
    ec = evaluator.config
    if not cfg.allow_other_dataset:
        check_dataset(ec, cfg.data, ev_state["path"])
    lm_rows = _lm_rows(cfg, ec, device)
    test_all = load_motions(cfg.data, "test", ec.frame_stride, ec.max_frames)
    train = load_motions(
        cfg.data,
        "train",
        ec.frame_stride,
        ec.max_frames,
        progress=cfg.progress,
        frames=test_all.num_frames,
    )
    if cfg.sequences and cfg.sequences < len(test_all):
        sel = _pick_spread(test_all, cfg.sequences, cfg.seed)
    else:
        sel = np.arange(len(test_all))
    test = test_all.take(sel)
    if len(test) < cfg.r_precision_pool:
        what = "sequences" if cfg.sequences else "split"
        raise EvaluatorInputError(
            what,
            f"{len(test)} test sequences are scored, fewer than one R-precision pool of "
            f"{cfg.r_precision_pool}; "
            + ("raise --sequences" if cfg.sequences else "build more instances per category"),
        )
    for name, row, _ in lm_rows:
        row.check_aligned(test_all, name)
    ext = FeatureExtractor(evaluator, device)
    encoder = SentenceEncoder()
    real_text = ext.text(test)
    real_motion = ext.motion(test)
    train_motion = ext.motion(train)
    lm_config = lm_rows[0][1].policy.config if lm_rows else LMConfig()
    retrieval = Retrieval(train, encoder)
    t_reg = time.perf_counter()
    regressor = (
        RegressorBaseline(
            train, RegressorConfig(steps=cfg.regressor_steps, seed=cfg.seed), encoder, cfg.progress
        )
        if "generation" in cfg.tasks and cfg.regressor_steps
        else None
    )
    regressor_s = time.perf_counter() - t_reg
    rows_of_task: dict[str, list] = {}
    for task in cfg.tasks:
        rows: list = [(name, row) for name, row, _ in lm_rows]
        rows.append(("Retrieval", RetrievalRow(retrieval, lm_config)))
        if task == "generation" and regressor is not None:
            rows.append(("Regressor", RegressorRow(regressor)))
        if task != "generation":
            rows.append(("Hold last frame", HoldRow(lm_config)))
        if task == "interpolation":
            rows.append(("Linear fill", LinearRow(lm_config)))
        rows_of_task[task] = rows
    volumes = Volumes()
    phys = None
    if cfg.physics_sequences and "generation" in cfg.tasks:
        from policies.evaluator.physics import PhysicsJudge

        phys_idx = _pick_spread(test, cfg.physics_sequences, cfg.seed + 1)
        phys_dt = _timesteps(cfg.data, sel[phys_idx])
        phys_target = np.array(
            [test.start[i, test.joint[i]] + test.joint_delta[i, -1] for i in phys_idx]
        )
        phys = PhysicsJudge(ec.frame_stride)
    geo = _pick_spread(test, cfg.geometry_sequences, cfg.seed) if cfg.geometry_sequences else None
    total = sum(len(r) for r in rows_of_task.values()) * cfg.replications
    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc="evaluate", unit="row")
    results: dict = {"tasks": {}, "config": asdict(cfg)}
    video_rows: dict[str, MotionSet] = {REAL: test}
    per_category: dict = {}
    timings: dict = {"regressor_training_s": regressor_s}
    for task in cfg.tasks:
        accs: dict[str, _Acc] = {REAL: _Acc()}
        frames = scored_frames(task, test.num_frames, lm_config)
        for r in range(cfg.replications):
            seed = cfg.seed + r
            a = accs[REAL]
            draw = np.random.default_rng([cfg.seed, r]).choice(
                len(train_motion), min(len(test), len(train_motion)), replace=False
            )
            a.add("fid", fid(train_motion[draw], real_motion))
            a.add("diversity", diversity_cosine(real_motion))
            a.add("diversity_euclidean", diversity_euclidean(real_motion, seed=seed))
            a.add("mmdist", mm_dist(real_text, real_motion))
            for k, v in enumerate(
                r_precision(real_text, real_motion, cfg.r_precision_pool, seed=seed)
            ):
                a.add(f"r_precision_top{k + 1}", v)
        if geo is not None and task == "generation":
            iv, pen = volumes(test, geo)
            accs[REAL].values.update({"iv_cm3": iv, "penetration_cm3": pen})
        if phys is not None and task == "generation":
            ok = phys(test, phys_idx, phys_dt, phys_target)
            accs[REAL].values["physics_success"] = [float(v) for v in ok]
        for name, row in rows_of_task[task]:
            acc = accs.setdefault(name, _Acc())
            t0 = time.perf_counter()
            for r in range(cfg.replications):
                seed = cfg.seed + r
                comp: Completion = (
                    row(task, test, seed)
                    if not hasattr(row, "policy")
                    else row(task, test, seed, idx=sel)
                )
                f = ext.motion(comp.motions)
                acc.add("fid", fid(real_motion, f))
                acc.add("diversity", diversity_cosine(f))
                acc.add("diversity_euclidean", diversity_euclidean(f, seed=seed))
                acc.add("mmdist", mm_dist(real_text, f))
                for k, v in enumerate(r_precision(real_text, f, cfg.r_precision_pool, seed=seed)):
                    acc.add(f"r_precision_top{k + 1}", v)
                for k, v in displacement(comp.motions, test, frames).items():
                    acc.add(k, v)
                if comp.tokens is not None:
                    acc.add("cuc", codebook_coverage(comp.tokens, comp.codebook_size))
                if r == 0 and task == "generation" and comp.motions.has_hand:
                    video_rows[name] = comp.motions
                if r == 0:
                    _per_category(
                        per_category,
                        task,
                        name,
                        comp.motions,
                        test,
                        frames,
                        f,
                        real_text,
                        real_motion,
                    )
                    if geo is not None and task == "generation" and comp.motions.has_hand:
                        iv, pen = volumes(comp.motions, geo)
                        acc.values.update({"iv_cm3": iv, "penetration_cm3": pen})
                    if phys is not None and task == "generation" and comp.motions.has_hand:
                        ok = phys(comp.motions, phys_idx, phys_dt, phys_target)
                        acc.values["physics_success"] = [float(v) for v in ok]
                if bar is not None:
                    bar.update(1)
            if task == "generation" and hasattr(row, "policy") and cfg.mmodality_texts:
                for r in range(cfg.replications):
                    acc.add("mmodality", _mmodality(row, test, sel, ext, cfg, cfg.seed + r))
            timings[f"{task}/{name}_s"] = time.perf_counter() - t0
        results["tasks"][task] = {n: a.summary() for n, a in accs.items()}
    if bar is not None:
        bar.close()
    if phys is not None:
        phys.close()
    seen: set[str] = set()
    for name, row, path in lm_rows:
        if "generation" in cfg.tasks and path not in seen:  # once per run (and tokenizer)
            seen.add(path)
            real_tokens = np.concatenate([row.corpus.sequence_tokens(i).numpy() for i in sel])
            results["tasks"]["generation"][REAL].setdefault(
                f"cuc ({name} tokenizer)",
                {
                    "mean": codebook_coverage(real_tokens, row.policy.config.codebook_size),
                    "interval": 0.0,
                    "n": 1,
                },
            )
    if cfg.video_sequences and "generation" in cfg.tasks:
        from policies.evaluator.video import sample_grid

        t0 = time.perf_counter()
        vid = _pick_spread(test, cfg.video_sequences, cfg.seed + 2)[: cfg.video_sequences]
        dts = _timesteps(cfg.data, sel[vid])
        os.makedirs(cfg.out, exist_ok=True)
        results["video"] = sample_grid(
            os.path.join(cfg.out, VIDEO_FILE), video_rows, vid, dts, ec.frame_stride
        )
        timings["video_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - t_start
    results.update(
        {
            "per_category": per_category,
            "timings": timings,
            "test_sequences": len(test),
            "train_sequences": len(train),
            "evaluator": {
                "path": ev_state["path"],
                "step": ev_state["step"],
                "separation": _last_metrics(ev_state),
            },
            "lm_runs": {name: path for name, _, path in lm_rows},
            "regressor_steps": cfg.regressor_steps,
        }
    )
    from policies.evaluator.table import write_outputs

    write_outputs(cfg.out, results)
    return results


def _timesteps(data: str, split_idx: np.ndarray) -> np.ndarray:
    """(M,) source seconds per frame of test-split sequences ``split_idx``."""
    from haoi_envs.data import HaoiLangDataset
    from haoi_envs.data.schema import TIMESTEP

    ds = HaoiLangDataset(data, split="test")
    return np.array([float(ds.raw(int(i))[TIMESTEP]) for i in split_idx])


def _last_metrics(state: dict) -> dict:
    hist = state.get("history") or []
    return dict(hist[-1]["metrics"]) if hist else {}


def _per_category(store, task, name, gen, real, frames, f, real_text, real_motion) -> None:
    for c in sorted(set(real.category)):
        idx = np.flatnonzero(np.asarray(real.category) == c)
        d = displacement(gen.take(idx), real.take(idx), frames)
        entry = store.setdefault(task, {}).setdefault(c, {})
        entry[name] = {"ade_mm": d["ade_mm"], "mmdist": mm_dist(real_text[idx], f[idx])}
        if REAL not in entry:
            entry[REAL] = {"mmdist": mm_dist(real_text[idx], real_motion[idx])}


def _mmodality(row, test: MotionSet, sel: np.ndarray, ext, cfg: ReportConfig, seed: int) -> float:
    """MModality of a token-model row: ``mmodality_samples`` samples for each of
    ``mmodality_texts`` instructions (spread over categories, fixed across replications)."""
    pick = _pick_spread(test, cfg.mmodality_texts, cfg.seed)
    rep = np.repeat(pick, cfg.mmodality_samples)
    sub = test.take(rep)
    tokens = row.tokens("generation", sel[rep], seed, starts=sub.start)
    f = ext.motion(row.decode(tokens, sub, carry=row.follow))
    return multimodality(f.reshape(len(pick), cfg.mmodality_samples, -1))


def _lm_rows(cfg: ReportConfig, ec, device) -> list:
    """(name, row, run path) of every token-model row: each run in each variant (the variants of
    one run share its per-sequence decoding rules)."""
    from policies.evaluator.rows import TokenModelRow
    from policies.lm.generate import SamplingConfig

    greedy_sampling = SamplingConfig(temperature=0.0)
    rows = []
    for name, run in cfg.lm_runs:
        row, path = _load_lm_row(run, cfg.data, ec, device)
        for v in cfg.lm_variants:
            rules, follow, greedy = LM_VARIANTS[v]
            sampling = greedy_sampling if greedy else row.sampling
            r = TokenModelRow(
                row.policy, row.corpus, sampling, follow, rules, rules_cache=row.rules_cache
            )
            rows.append((name if v == "default" else f"{name}, {v}", r, path))
    return rows


def _load_lm_row(run: str, data: str, ec, device):
    """A token-model row of a language-model run, with its tokenised test split."""
    from policies.evaluator.rows import TokenModelRow
    from policies.lm.checkpoint import tokenizer_checksum
    from policies.lm.corpus import load_corpus
    from policies.lm.errors import LMCheckpointError
    from policies.lm.policy import TokenPolicy
    from policies.lm.trainer import CORPUS_DIR

    policy = TokenPolicy.load(run, device=device)
    c = policy.config
    if (c.frame_stride, c.max_frames) != (ec.frame_stride, ec.max_frames):
        raise LMCheckpointError(
            run,
            f"its keyframe rule (stride {c.frame_stride}, at most {c.max_frames}) differs "
            f"from the evaluator's (stride {ec.frame_stride}, at most {ec.max_frames}); train "
            "an evaluator with the same rule",
        )
    tok_ck, sha = tokenizer_checksum(os.path.join(run, "tokenizer"))
    search = _train_search(run)
    corpus = load_corpus(
        data, "test", policy.tokenizer, sha, c, os.path.join(run, CORPUS_DIR), search
    )
    return TokenModelRow(policy, corpus), os.path.abspath(run)


def _train_search(run: str) -> int:
    path = os.path.join(run, "lm_train_config.json")
    try:
        with open(path) as f:
            return int(json.load(f).get("search", 8))
    except (OSError, ValueError):
        return 8
