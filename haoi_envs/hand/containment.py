"""Inside/outside tests against the posed hand mesh (union of its 16 closed parts)."""

from __future__ import annotations

import math

import numpy as np
import torch

from haoi_envs.constants import NUM_HAND_VERTICES
from haoi_envs.errors import InvalidArgumentError
from haoi_envs.hand.mesh_template import FACES, NUM_PARTS, PART_OF_FACE
from haoi_envs.hand.model import HandOutput

POINT_CHUNK = 2048
"""Points per chunk of the winding-number computation (bounds memory to about 25 MB a chunk)."""


def part_winding_numbers(points: torch.Tensor, vertices: torch.Tensor) -> torch.Tensor:
    """Generalised winding number of each point with respect to each closed part.

    For a closed, outward-oriented part the winding number is 1 inside and 0 outside (exact up
    to rounding away from the surface); it is computed as the sum of the signed solid angles of
    the part's triangles (Van Oosterom and Strackee) over 4 pi.

    Args:
        points: (..., P, 3) query points, metres; leading dims equal to those of ``vertices`` or
            absent ((P, 3) is tested against every hand).
        vertices: (..., 778, 3) posed hand vertices.

    Returns:
        (..., P, 16) winding numbers.

    Raises:
        InvalidArgumentError: wrong shapes.
    """
    if vertices.ndim < 2 or tuple(vertices.shape[-2:]) != (NUM_HAND_VERTICES, 3):
        raise InvalidArgumentError(
            f"vertices: expected shape (..., {NUM_HAND_VERTICES}, 3), got {tuple(vertices.shape)}"
        )
    lead = tuple(vertices.shape[:-2])
    if points.ndim < 2 or points.shape[-1] != 3 or tuple(points.shape[:-2]) not in ((), lead):
        raise InvalidArgumentError(
            f"points: expected shape (P, 3) or {(*lead, 'P', 3)}, got {tuple(points.shape)}"
        )
    points = points.to(vertices.dtype)
    faces = torch.as_tensor(np.array(FACES), device=vertices.device)
    part = torch.as_tensor(np.array(PART_OF_FACE), device=vertices.device)
    tri = vertices[..., faces, :]  # (..., F, 3, 3)
    out = []
    for start in range(0, points.shape[-2], POINT_CHUNK):
        p = points[..., start : start + POINT_CHUNK, :]
        d = tri[..., None, :, :, :] - p[..., :, None, None, :]  # (..., P, F, 3, 3)
        a, b, c = d.unbind(-2)
        la, lb, lc = (torch.linalg.vector_norm(x, dim=-1) for x in (a, b, c))
        num = (a * torch.linalg.cross(b, c, dim=-1)).sum(-1)
        den = la * lb * lc + (a * b).sum(-1) * lc + (a * c).sum(-1) * lb + (b * c).sum(-1) * la
        omega = 2.0 * torch.atan2(num, den)  # (..., P, F)
        w = torch.zeros(*omega.shape[:-1], NUM_PARTS, dtype=omega.dtype, device=omega.device)
        w.index_add_(w.ndim - 1, part, omega)
        out.append(w / (4.0 * math.pi))
    return torch.cat(out, -2)


def hand_contains(points: torch.Tensor, output: HandOutput | torch.Tensor) -> torch.Tensor:
    """Whether each point lies inside the hand (inside any of its 16 closed parts).

    Args:
        points: (..., P, 3) or (P, 3) query points, metres (tensor or array).
        output: the posed hand (:class:`HandOutput`) or its (..., 778, 3) vertices.

    Returns:
        (..., P) booleans.

    Raises:
        InvalidArgumentError: wrong shapes.
    """
    vertices = output.vertices if isinstance(output, HandOutput) else torch.as_tensor(output)
    pts = torch.as_tensor(points, device=vertices.device)
    with torch.no_grad():
        return (part_winding_numbers(pts, vertices.detach()) > 0.5).any(-1)
