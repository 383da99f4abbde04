"""The paper's generation metrics on evaluator features (appendix "Evaluation Metrics").

Every function takes features as arrays (N, D) and returns floats; they follow the text-to-motion
protocol (Guo et al., CVPR 2022) that the paper's metrics come from:

* :func:`fid`: Frechet distance between Gaussians fitted to two feature sets;
* :func:`diversity_cosine`: the appendix's mean pairwise cosine distance;
* :func:`diversity_euclidean`: the literature's mean Euclidean distance over random pairs;
* :func:`multimodality`: mean pairwise distance among samples of one instruction;
* :func:`mm_dist`, :func:`r_precision`: distances and ranks between motions and their texts;
* :func:`mean_interval`: a replicated figure's mean and 95% interval (1.96 std / sqrt(n)).
"""

from __future__ import annotations

import numpy as np

from policies.evaluator.errors import EvaluatorInputError

R_PRECISION_POOL = 32
"""Texts each motion is ranked against (its own and 31 others)."""
DIVERSITY_PAIRS = 300
"""Random pairs of the Euclidean diversity."""


def _features(name: str, f, min_rows: int = 1) -> np.ndarray:
    a = np.asarray(f, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] < min_rows or not np.isfinite(a).all():
        raise EvaluatorInputError(
            name, f"expected finite (N >= {min_rows}, D) features, got shape {a.shape}"
        )
    return a


def gaussian(features) -> tuple[np.ndarray, np.ndarray]:
    """Mean (D,) and covariance (D, D) of (N, D) features (N >= 2)."""
    f = _features("features", features, 2)
    return f.mean(0), np.cov(f, rowvar=False)


def _psd_sqrt(c: np.ndarray) -> np.ndarray:
    w, v = np.linalg.eigh((c + c.T) / 2)
    return (v * np.sqrt(np.clip(w, 0, None))) @ v.T


def frechet_distance(mu1, cov1, mu2, cov2) -> float:
    """||mu1 - mu2||^2 + Tr(cov1 + cov2 - 2 (cov1 cov2)^(1/2)).

    The trace of the root is computed in its symmetric form, Tr((S1^(1/2) cov2 S1^(1/2))^(1/2))
    with S1 = cov1 (equal for covariances, and real and stable when they are near-singular).
    """
    mu1, mu2 = np.asarray(mu1, np.float64), np.asarray(mu2, np.float64)
    cov1, cov2 = np.atleast_2d(cov1).astype(np.float64), np.atleast_2d(cov2).astype(np.float64)
    r1 = _psd_sqrt(cov1)
    w = np.linalg.eigvalsh(r1 @ cov2 @ r1)
    tr_root = float(np.sqrt(np.clip(w, 0, None)).sum())
    d = float(((mu1 - mu2) ** 2).sum() + np.trace(cov1) + np.trace(cov2) - 2.0 * tr_root)
    return max(d, 0.0)


def fid(real, generated) -> float:
    """Frechet distance between Gaussians fitted to real and generated (N, D) features."""
    return frechet_distance(*gaussian(real), *gaussian(generated))


def diversity_cosine(features) -> float:
    """The appendix's Diversity: 2 / (N (N - 1)) * sum_{i<j} (1 - cos(f_i, f_j))."""
    f = _features("features", features, 2)
    u = f / np.maximum(np.linalg.norm(f, axis=1, keepdims=True), 1e-12)
    c = u @ u.T
    n = len(f)
    return float((n * n - c.sum()) / (n * (n - 1)))


def diversity_euclidean(features, pairs: int = DIVERSITY_PAIRS, seed: int = 0) -> float:
    """Mean Euclidean distance between ``pairs`` random pairs of distinct rows.

    As in the text-to-motion protocol: two index draws of size ``pairs`` (without replacement
    when there are enough rows), paired in order.
    """
    f = _features("features", features, 2)
    rng = np.random.default_rng(seed)
    n = len(f)
    replace = n < pairs
    a = rng.choice(n, pairs, replace=replace)
    b = rng.choice(n, pairs, replace=replace)
    same = a == b
    b[same] = (b[same] + 1) % n
    return float(np.linalg.norm(f[a] - f[b], axis=1).mean())


def multimodality(groups) -> float:
    """The appendix's MModality: per instruction, 2 / (K (K - 1)) * sum_{i<j} ||x_i - x_j||,
    averaged over instructions.

    Args:
        groups: (G, K, D) features of K >= 2 samples for each of G instructions.
    """
    g = np.asarray(groups, np.float64)
    if g.ndim != 3 or g.shape[1] < 2:
        raise EvaluatorInputError("groups", f"expected (G, K >= 2, D), got shape {g.shape}")
    d = np.linalg.norm(g[:, :, None] - g[:, None], axis=-1)  # (G, K, K)
    K = g.shape[1]
    return float((d.sum((1, 2)) / (K * (K - 1))).mean())


def mm_dist(text, motion) -> float:
    """MMDist: mean Euclidean distance between each motion's feature and its text's."""
    t, m = _features("text", text), _features("motion", motion)
    if t.shape != m.shape:
        raise EvaluatorInputError("motion", f"shape {m.shape} does not match the texts' {t.shape}")
    return float(np.linalg.norm(t - m, axis=1).mean())


def r_precision(
    text, motion, pool: int = R_PRECISION_POOL, top: int = 3, seed: int = 0
) -> np.ndarray:
    """R-precision top-1..top: each motion ranked against a pool of texts (its own and
    ``pool - 1`` others) by Euclidean distance.

    The pairs are shuffled with ``seed`` and cut into pools of ``pool``; a short last pool is
    dropped.

    Returns:
        (top,) the fraction of motions whose own text is among the k nearest, k = 1..top.

    Raises:
        EvaluatorInputError: fewer pairs than one pool.
    """
    t, m = _features("text", text), _features("motion", motion)
    if t.shape != m.shape:
        raise EvaluatorInputError("motion", f"shape {m.shape} does not match the texts' {t.shape}")
    n = len(t)
    if n < pool:
        raise EvaluatorInputError(
            "split",
            f"{n} sequences is fewer than one R-precision pool of {pool}; use a larger "
            "split or a smaller pool",
        )
    order = np.random.default_rng(seed).permutation(n)
    hits = np.zeros(top)
    count = 0
    for c in range(0, n - pool + 1, pool):
        idx = order[c : c + pool]
        d = np.linalg.norm(m[idx, None] - t[None, idx], axis=-1)  # (pool, pool): motion x text
        own = np.diag(d)
        rank = (d < own[:, None]).sum(1)  # texts strictly nearer than the own one
        for k in range(top):
            hits[k] += (rank <= k).sum()
        count += pool
    return hits / count


def mean_interval(values) -> tuple[float, float]:
    """(mean, 1.96 * std / sqrt(n)) of replicated values (population std, as the protocol)."""
    v = np.asarray(values, np.float64).reshape(-1)
    if v.size == 0:
        return float("nan"), float("nan")
    return float(v.mean()), float(1.96 * v.std() / np.sqrt(v.size))
