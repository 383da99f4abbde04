"""Held-out reconstruction metrics: MPJPE, vertex error, J error, penetration, codebook use."""

from __future__ import annotations

import math

import torch

from policies.tokenizer.frames import FrameTable
from policies.tokenizer.losses import object_signed_distances

VOLUME_VOXEL_M = 0.005
"""Voxel edge of the approximate penetration volume, m."""
VOLUME_FRAMES = 16
"""Default frames (evenly spaced) on which the penetration volume is estimated (the slow part)."""
VOLUME_MAX_POINTS = 256
"""At most this many candidate voxels per frame go through the (slow) hand containment test;
more are subsampled evenly and the count is scaled back."""
VOLUME_NEAR_M = 0.015
"""Candidates farther than this from every hand vertex are outside the hand (it is thinner)."""


def codebook_stats(indices: torch.Tensor, num_codes: int) -> tuple[float, float]:
    """Codebook Update Coverage and perplexity of a set of token ids.

    Args:
        indices: (...,) int token ids of one codebook.
        num_codes: the codebook size K.

    Returns:
        (fraction of the K entries used at least once, exp(entropy of the usage distribution)).
    """
    counts = torch.bincount(indices.flatten().long(), minlength=num_codes).double()
    if counts.sum() == 0:
        return 0.0, 0.0
    p = counts / counts.sum()
    ent = -(p[p > 0] * p[p > 0].log()).sum()
    return float((counts > 0).double().mean()), float(math.exp(float(ent)))


def penetration_volume_m3(vertices: torch.Tensor, obj, q: torch.Tensor) -> float:
    """Approximate volume where one posed hand and its object overlap, m^3.

    Voxel centres on a ``VOLUME_VOXEL_M`` grid over the hand's bounding box that lie inside the
    object (SDF < 0) and inside the hand (winding number) are counted.

    Args:
        vertices: (778, 3) hand vertices, object frame, m.
        obj: the articulated object.
        q: (J,) its joint state.
    """
    from haoi_envs.hand import hand_contains

    lo, hi = vertices.amin(0), vertices.amax(0)
    axes = [torch.arange(float(a), float(b) + VOLUME_VOXEL_M, VOLUME_VOXEL_M) for a, b in
            zip(lo, hi, strict=True)]  # fmt: skip
    grid = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    poses = obj.part_poses_torch(q[None].double())[0].float()
    inside_obj = obj.signed_distance_torch(grid, poses) < 0
    cand = grid[inside_obj]
    if cand.shape[0]:
        cand = cand[torch.cdist(cand, vertices).amin(1) < VOLUME_NEAR_M]
    if cand.shape[0] == 0:
        return 0.0
    scale = 1.0
    if cand.shape[0] > VOLUME_MAX_POINTS:
        scale = cand.shape[0] / VOLUME_MAX_POINTS
        cand = cand[torch.linspace(0, cand.shape[0] - 1, VOLUME_MAX_POINTS).round().long()]
    n = float(hand_contains(cand, vertices).sum()) * scale
    return n * VOLUME_VOXEL_M**3


@torch.no_grad()
def evaluate(
    model,
    table: FrameTable,
    batch_size: int = 512,
    volume_frames: int = VOLUME_FRAMES,
    search: int = 1,
) -> dict[str, float]:
    """Reconstructs every frame of a table through its tokens and measures the errors.

    Ground truth is the hand model evaluated at the dataset's (R, P, T), so the errors measure
    the tokenizer, not the dataset's keypoint rounding.

    Args:
        model: a :class:`~policies.tokenizer.model.TokenizerModel`.
        table: the held-out frames.
        batch_size: frames per forward pass.
        volume_frames: frames on which the penetration volume is estimated (0: skip it).
        search: the encoder's candidates per searched token (``TokenizerModel.encode``; 1:
            nearest entries, as in training's validation).

    Returns:
        ``mpjpe_mm``, ``vertex_error_mm``, ``joint_error`` (mean |J_hat - J|, rad or m; only with
        <j>), ``joint_error_deg`` (revolute frames), ``joint_error_mm`` (prismatic frames),
        ``penetration_depth_mm`` (mean over frames of the deepest vertex inside the object),
        ``penetration_frac`` (frames with a vertex inside), ``penetration_volume_cm3``
        (approximate, on up to ``volume_frames`` frames), and per codebook ``cuc_<name>`` and
        ``perplexity_<name>``, ``mpjpe_mm_<category>`` per object category; also ``frames``.
    """
    was = model.training
    model.eval()
    c = model.config
    dev = model.eye6.device
    sums = {"kp": 0.0, "v": 0.0, "depth": 0.0, "pen": 0.0, "jerr": 0.0}
    jrev, jpri = [], []
    toks, vols = [], []
    per_cat: dict[str, list] = {}
    n = len(table)
    vol_frames = set(
        torch.linspace(0, max(n - 1, 0), min(volume_frames, n)).round().long().tolist()
    )
    for s in range(0, n, batch_size):
        idx = torch.arange(s, min(n, s + batch_size))
        b = table.batch(idx).to(dev)
        tokens = model.encode(b, search=search)
        out = model.decode(tokens, b.object_index, b.objects, b.shape, b.joint)
        shape = None if not bool(b.shape.any()) else b.shape
        gt = model.hand(b.rot, b.pose, b.trans, shape)
        kp_err = (out.keypoints - gt.keypoints).norm(dim=-1).mean(-1)  # (B,) m
        sums["kp"] += float(kp_err.sum())
        for k in torch.unique(b.object_index).tolist():
            cat = b.objects.keys[k][0]
            sel = b.object_index == k
            acc = per_cat.setdefault(cat, [0.0, 0])
            acc[0] += float(kp_err[sel].sum())
            acc[1] += int(sel.sum())
        sums["v"] += float((out.vertices - gt.vertices).norm(dim=-1).mean(-1).sum())
        sd = object_signed_distances(out.vertices, b.q, b.object_index, b.objects)
        depth = (-sd).clamp(min=0).amax(-1)
        sums["depth"] += float(depth.sum())
        sums["pen"] += float((depth > 0).sum())
        if out.joint_vec is not None:
            e = (out.joint_vec - b.joint_vec).norm(dim=-1)
            sums["jerr"] += float(e.sum())
            rev = table.revolute[idx].to(dev)
            jrev.append(e[rev])
            jpri.append(e[~rev])
        toks.append(tokens.cpu())
        for k, i in enumerate(idx.tolist()):
            if i in vol_frames:
                obj = b.objects.objects[int(b.object_index[k])]
                q = b.q[k, : obj.num_joints].cpu()
                vols.append(penetration_volume_m3(out.vertices[k].cpu(), obj, q))
    model.train(was)
    m = max(n, 1)
    res = {"frames": float(n), "mpjpe_mm": 1000 * sums["kp"] / m,
           "vertex_error_mm": 1000 * sums["v"] / m,
           "penetration_depth_mm": 1000 * sums["depth"] / m, "penetration_frac": sums["pen"] / m,
           }  # fmt: skip
    if vols:
        res["penetration_volume_cm3"] = 1e6 * sum(vols) / len(vols)
    for cat, (total, count) in sorted(per_cat.items()):
        res[f"mpjpe_mm_{cat}"] = 1000 * total / max(count, 1)
    if c.has_joint:
        res["joint_error"] = sums["jerr"] / m
        rev_err = torch.cat(jrev) if jrev else None
        pri_err = torch.cat(jpri) if jpri else None
        if rev_err is not None and rev_err.numel():
            res["joint_error_deg"] = float(torch.rad2deg(rev_err).mean())
        if pri_err is not None and pri_err.numel():
            res["joint_error_mm"] = float(1000 * pri_err.mean())
    if toks:
        all_tokens = torch.cat(toks)
        names = c.token_names
        for book in c.codebook_names:
            cols = [i for i, t in enumerate(names) if c.shared_codebook or t == book]
            cuc, ppl = codebook_stats(all_tokens[:, cols], c.codebook_size)
            res[f"cuc_{book}"], res[f"perplexity_{book}"] = cuc, ppl
    return res
