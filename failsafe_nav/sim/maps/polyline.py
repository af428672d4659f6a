"""Batched polyline geometry shared by the perimeter and corridor generators."""

from __future__ import annotations

import torch


def segment_lengths(vertices: torch.Tensor) -> torch.Tensor:
    """Lengths (n, S) of the S segments of polylines ``vertices`` (n, S + 1, 2)."""
    return torch.linalg.vector_norm(vertices[:, 1:] - vertices[:, :-1], dim=-1)


def points_at(vertices: torch.Tensor, arc: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Points (n, M, 2) at arc lengths ``arc`` (n, M) along polylines, and the segment index of each.

    Arc lengths beyond the end are clamped to the last segment.
    """
    lengths = segment_lengths(vertices)
    cumulative = torch.cat([lengths.new_zeros(lengths.shape[0], 1), torch.cumsum(lengths, 1)], 1)
    segment = torch.searchsorted(cumulative.contiguous(), arc.contiguous(), right=True) - 1
    segment = segment.clamp(0, lengths.shape[1] - 1)
    start = vertices.gather(1, segment[..., None].expand(-1, -1, 2))
    end = vertices.gather(1, (segment + 1)[..., None].expand(-1, -1, 2))
    length = lengths.gather(1, segment).clamp_min(1e-9)
    fraction = ((arc - cumulative.gather(1, segment)) / length).clamp(0.0, 1.0)
    return start + fraction[..., None] * (end - start), segment


def distance_to_polyline(points: torch.Tensor, vertices: torch.Tensor) -> torch.Tensor:
    """Distance (n, M) from ``points`` (n, M, 2) to the nearest segment of ``vertices`` (n, S + 1, 2)."""
    a = vertices[:, None, :-1]  # (n, 1, S, 2)
    ab = vertices[:, None, 1:] - a
    ap = points[:, :, None] - a  # (n, M, S, 2)
    t = ((ap * ab).sum(-1) / (ab * ab).sum(-1).clamp_min(1e-9)).clamp(0.0, 1.0)
    closest = a + t[..., None] * ab
    return torch.linalg.vector_norm(points[:, :, None] - closest, dim=-1).amin(-1)
