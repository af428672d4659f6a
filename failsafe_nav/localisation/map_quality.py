"""How good a localiser's own map is, against the true landmarks: mapped vs seen, duplicates, error."""

from __future__ import annotations

import torch

SEEN_ENOUGH = 3  # a landmark observed this often must be in the map


def map_quality(
    means: torch.Tensor, used: torch.Tensor, landmarks: torch.Tensor, mask: torch.Tensor, times_observed: torch.Tensor
) -> dict[str, torch.Tensor]:
    """Per env (B,): the map ``means`` (B, M, 2) m with its used slots ``used`` (B, M) against the
    true ``landmarks`` (B, L, 2) m, real where ``mask`` (B, L), each observed ``times_observed``
    (B, L) times. Every map slot belongs to its nearest true landmark.

    Returns ``landmarks_seen`` (observed at least once), ``landmarks_seen_enough`` (at least
    :data:`SEEN_ENOUGH` times), ``map_slots`` (slots used), ``landmarks_mapped`` (true landmarks
    with a slot), ``duplicates`` (slots beyond one per mapped landmark), ``unmapped_seen_enough``
    (seen enough but without a slot), ``landmark_error_sum`` (m, summed over used slots: distance to
    their landmark)."""
    gap = torch.linalg.vector_norm(means[:, :, None, :] - landmarks[:, None, :, :], dim=-1)  # (B, M, L)
    gap = gap.masked_fill(~mask[:, None, :], torch.inf)
    distance, owner = gap.min(-1)  # (B, M)
    owned = (torch.nn.functional.one_hot(owner, landmarks.shape[1]).bool() & used[..., None]).any(1)  # (B, L)
    seen_enough = (times_observed >= SEEN_ENOUGH) & mask
    slots = used.sum(-1)
    mapped = owned.sum(-1)
    return {
        "landmarks_seen": ((times_observed > 0) & mask).sum(-1).float(),
        "landmarks_seen_enough": seen_enough.sum(-1).float(),
        "map_slots": slots.float(),
        "landmarks_mapped": mapped.float(),
        "duplicates": (slots - mapped).float(),
        "unmapped_seen_enough": (seen_enough & ~owned).sum(-1).float(),
        "landmark_error_sum": torch.where(used & torch.isfinite(distance), distance, 0.0).sum(-1),
    }


def summarise_map_quality(records: dict[str, torch.Tensor]) -> dict[str, float]:
    """Totals over episodes: mean slots and mapped landmarks per episode, the share of slots that
    are duplicates, the landmarks seen enough but left unmapped, and the mean landmark error (m)."""
    slots = float(records["map_slots"].sum())
    return {
        "landmarks_seen_enough_mean": float(records["landmarks_seen_enough"].mean()),
        "landmarks_mapped_mean": float(records["landmarks_mapped"].mean()),
        "map_slots_mean": float(records["map_slots"].mean()),
        "duplicate_fraction": float(records["duplicates"].sum()) / slots if slots else 0.0,
        "unmapped_seen_enough_total": float(records["unmapped_seen_enough"].sum()),
        "landmark_error_mean": float(records["landmark_error_sum"].sum()) / slots if slots else None,
    }
