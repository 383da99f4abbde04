"""Generated sequences for demonstrations: the language model's proposals for dataset tasks.

For each chosen sequence of a split, the token policy proposes one sequence from the same
instruction, object and start joint state (greedy decoding by default, the plans a controller
executes; a sampling configuration gives varied sequences, one seed per source index),
written as ``<out>/<category>_<index>.npz`` in the format ``haoi demos build --generated`` reads
(:mod:`robots.demos.generated`: the dataset-format arrays and meta, plus ``task``, ``start`` and
``goal`` of the source, the instructed target).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from haoi_envs.atomic import atomic_savez


def write_generated(
    run: str,
    data: str,
    split: str,
    category: str,
    indices: list[int],
    out: str,
    progress=None,
    sampling=None,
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
            (:data:`policies.lm.policy.PLAN_SAMPLING`). The seed of index i is i.

    Returns:
        The files, one per index.
    """
    from haoi_envs.data.dataset import HaoiLangDataset
    from haoi_envs.objects import make_object
    from policies.lm.policy import PLAN_SAMPLING, TokenPolicy

    Path(out).mkdir(parents=True, exist_ok=True)
    ds = HaoiLangDataset(data, split=split, categories=[category], verify=False)
    policy = None
    files = []
    for i in indices:
        path = Path(out) / f"{category}_{i:06d}.npz"
        files.append(path)
        if path.is_file():
            continue
        if policy is None:
            policy = TokenPolicy.load(run, device="cpu")
        r = ds.raw(i)
        obj = make_object(category, int(r["instance"]), variant=str(r["variant"]) or None)
        (seq,) = policy.propose(
            str(r["instruction"]), obj, "generation", n=1, seed=int(i),
            joint=int(r["joint"]), q_start=np.asarray(r["start"], np.float64),
            sampling=PLAN_SAMPLING if sampling is None else sampling,
        )  # fmt: skip
        meta = {k: np.asarray(v) for k, v in seq.meta.items()}
        facts = {
            "task": np.asarray(str(r["task"])),
            "start": np.asarray(r["start"], np.float64),
            "goal": np.asarray(r["goal"], np.float64),
            "source_index": np.asarray(int(i)),
        }
        atomic_savez(path, {**seq.arrays, **meta, **facts})
        if progress is not None:
            progress()
    ds.close()
    return files
