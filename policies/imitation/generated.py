"""Generated sequences for demonstrations: the language model's proposals for dataset tasks.

For each chosen sequence of a split, the token policy proposes one sequence from the same
instruction and object, starting where the source's motion starts
(:func:`haoi_envs.data.schema.motion_start`, the state its instruction describes; greedy
decoding by default, the plans a controller executes; a sampling configuration gives varied
sequences, one seed per source index),
written as ``<out>/<category>_<index>.npz`` in the format ``haoi demos build --generated`` reads
(:mod:`robots.demos.generated`: the dataset-format arrays and meta, plus ``task``, ``start`` and
``goal`` of the source, the instructed target).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from haoi_envs.atomic import atomic_savez

RETRY_SEED = 1_000_003
"""Seed offset of each further attempt (:func:`write_generated`)."""


def generated_name(category: str, index: int, attempt: int = 0) -> str:
    """The file name of a task's generated sequence: ``<category>_<index>[_r<attempt>].npz``."""
    return f"{category}_{index:06d}" + (f"_r{attempt}" if attempt else "") + ".npz"


def source_index(name: str) -> int:
    """The source index a :func:`generated_name` file was generated for."""
    stem = Path(name).stem
    head, _, tail = stem.rpartition("_")
    if tail.startswith("r"):  # a further attempt: <category>_<index>_r<k>
        head, _, tail = head.rpartition("_")
    return int(tail)


def write_generated(
    run: str,
    data: str,
    split: str,
    category: str,
    indices: list[int],
    out: str,
    progress=None,
    sampling=None,
    attempt: int = 0,
) -> list[Path]:
    """Proposes one sequence per source index and writes it (existing files are kept).

    Args:
        run: a ``haoi train lm`` run.
        data: the HAOI-Lang dataset.
        split: the sources' split.
        category: the sources' category.
        indices: indices in ``HaoiLangDataset(data, split, categories=[category])``.
        out: output directory.
        progress: called after each sequence (a progress bar's ``update``), or None.
        sampling: a :class:`policies.lm.generate.SamplingConfig`; None: greedy
            (:data:`policies.lm.policy.PLAN_SAMPLING`) for attempt 0, and the default sampling
            (:data:`policies.lm.generate.DEFAULT_SAMPLING`) for later attempts, since greedy
            decoding would repeat the first. The seed of index i is i (plus ``RETRY_SEED``
            times the attempt).
        attempt: 0 for a task's first proposal (``<category>_<index>.npz``); k > 0 for a
            further one (``<category>_<index>_r<k>.npz``), drawn for a task whose first
            proposals the demos builder did not keep.

    Returns:
        The files, one per index.
    """
    from haoi_envs.data.dataset import HaoiLangDataset
    from haoi_envs.data.schema import motion_start
    from haoi_envs.objects import make_object
    from policies.lm.generate import DEFAULT_SAMPLING
    from policies.lm.policy import PLAN_SAMPLING, TokenPolicy

    if sampling is None:
        sampling = PLAN_SAMPLING if attempt == 0 else DEFAULT_SAMPLING
    Path(out).mkdir(parents=True, exist_ok=True)
    ds = HaoiLangDataset(data, split=split, categories=[category], verify=False)
    policy = None
    files = []
    for i in indices:
        path = Path(out) / generated_name(category, i, attempt)
        files.append(path)
        if path.is_file():
            continue
        if policy is None:
            policy = TokenPolicy.load(run, device="cpu")
        r = ds.raw(i)
        obj = make_object(category, int(r["instance"]), variant=str(r["variant"]) or None)
        start = motion_start(r)
        (seq,) = policy.propose(
            str(r["instruction"]), obj, "generation", n=1, seed=int(i) + RETRY_SEED * attempt,
            joint=int(r["joint"]), q_start=start, sampling=sampling,
        )  # fmt: skip
        meta = {k: np.asarray(v) for k, v in seq.meta.items()}
        facts = {
            "task": np.asarray(str(r["task"])),
            "start": start,
            "goal": np.asarray(r["goal"], np.float64),
            "source_index": np.asarray(int(i)),
        }
        atomic_savez(path, {**seq.arrays, **meta, **facts})
        if progress is not None:
            progress()
    ds.close()
    return files
