"""Data association for EKF-SLAM: which observation re-observes which mapped landmark (by slot, or
by maximum likelihood one to one under a gate pair), which opens a new map slot, and the tentative
landmarks of nearest association (counted sightings, forgotten when unseen where they should be
seen). :class:`LandmarkAssociation` is the part of :class:`~.filter.EKFSLAMLocaliser` that does it,
on the filter's state (``mean``, ``covariance``, ``first_map``, ``slot_of``, ``slots_used``,
``sightings``, ``unseen``, ``dropped``) and settings."""

from __future__ import annotations

import math

import torch

from failsafe_nav.localisation.ekf_slam.gaussian import POSE
from failsafe_nav.localisation.range_bearing import mahalanobis_squared
from failsafe_nav.localisation.uncertainty import CHI2_2DOF_99, CHI2_2DOF_9999
from failsafe_nav.sim.kinematics import wrap_angle


def one_to_one(distance: torch.Tensor, gate: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Greedy one-to-one assignment of observations to landmarks by ascending ``distance``
    (B, K, U): repeatedly the closest free pair under ``gate``, so no two observations of one scan
    take the same landmark (the mutual exclusion of joint compatibility, without its search).
    Returns the landmark index (B, K) and whether each observation got one (B, K). K rounds of
    batched tensor work: no host reads."""
    batch, k, live = distance.shape
    match = torch.zeros(batch, k, dtype=torch.long, device=distance.device)
    matched = torch.zeros(batch, k, dtype=torch.bool, device=distance.device)
    if live == 0:
        return match, matched
    free = distance.clone()
    rows = torch.arange(batch, device=distance.device)
    for _ in range(k):
        best, flat = free.view(batch, -1).min(-1)
        take = best < gate
        observation, landmark = flat // live, flat % live
        match[rows, observation] = torch.where(take, landmark, match[rows, observation])
        matched[rows, observation] |= take
        free[rows, observation] = torch.where(take[:, None], math.inf, free[rows, observation])
        free[rows, :, landmark] = torch.where(take[:, None], math.inf, free[rows, :, landmark])
    return match, matched


class LandmarkAssociation:
    """Association and map-slot bookkeeping of :class:`~.filter.EKFSLAMLocaliser` (a mixin: it works
    on the filter's state and calls its ``_linearised_observation``)."""

    def _allocate(self, opening: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Next free map slots (B, K) for the ``opening`` observations in order, and whether each
        fits in the capacity; ``slots_used`` advances by the ones that fit. With tentative
        landmarks the free slots are taken in ascending order, the holes a forgotten landmark left
        first, and ``slots_used`` is the used prefix."""
        rank = torch.cumsum(opening.long(), -1) - opening.long()
        if not self.tentative:
            fresh = self.slots_used[:, None] + rank
            fits = opening & (fresh < self.num_slots)
            self.slots_used += fits.sum(-1)
            return fresh, fits
        free = self.sightings[:, :-1] == 0
        order = torch.argsort((~free).to(torch.int8), dim=-1, stable=True)  # the free slots first, ascending
        fresh = order.gather(1, rank.clamp_max(self.num_slots - 1))
        fits = opening & (rank < free.sum(-1, keepdim=True))
        self.slots_used = torch.maximum(self.slots_used, torch.where(fits, fresh + 1, 0).amax(-1))  # K >= 1 here
        self._count_sightings(torch.where(fits, fresh, self.num_slots))
        return fresh, fits

    def _associate(self, z, valid, env_slot, n: int):
        """Target map slot (B, K) of every observation, which are known landmarks and which open new ones."""
        scratch = self.num_slots
        if self.association == "known":
            mapped = self.slot_of.gather(1, env_slot)
            opening = valid & (mapped < 0)
            fresh, fits = self._allocate(opening)
            # record the new slots by a scatter (a boolean index would read back); the rest to a dump column
            slot_of = torch.cat([self.slot_of, self.slot_of[:, :1]], 1)
            slot_of.scatter_(1, torch.where(fits, env_slot, self.slot_of.shape[1]), fresh)
            self.slot_of = slot_of[:, :-1].contiguous()
            known = valid & (mapped >= 0)  # the outlier gate acts in :meth:`correct`, on the same state
            target = torch.where(known, mapped, torch.where(fits, fresh, scratch))
            return target, known, fits
        distance = self._association_distances(z, n)  # (B, K, U)
        match, matched = one_to_one(distance.masked_fill(~valid[..., None], math.inf), CHI2_2DOF_99)
        known = valid & matched
        nearest = distance.min(-1).values if distance.shape[-1] else torch.full(valid.shape, math.inf, device=z.device)
        # a gate pair: an observation neither close enough to re-observe a landmark nor far enough
        # from every one to open a new one is ambiguous, and dropped rather than made a duplicate
        opening = valid & ~known & (nearest > CHI2_2DOF_9999)
        self.dropped += (valid & ~known & ~opening).sum(-1)
        if self.tentative:  # a re-observation counts towards confirmation
            self._count_sightings(torch.where(known, match, scratch))
        fresh, fits = self._allocate(opening)
        target = torch.where(known, match, torch.where(fits, fresh, scratch))
        return target, known, fits

    def _forget_unconfirmed(self, n: int) -> None:
        """One more step unseen for every used slot whose estimate is within the sensor range of the
        pose estimate; a tentative landmark unseen there for longer than the timeout is
        marginalised out: its mean, first estimate, rows and columns zeroed (``n`` state entries
        cover every used slot) and its slot freed."""
        used = (n - self.map_start) // 2
        landmarks = self.mean[:, self.map_start : n].view(len(self.mean), used, 2)
        in_range = torch.linalg.vector_norm(landmarks - self.mean[:, None, :2], dim=-1) < self.sensor_range
        self.unseen[:, :used] += ((self.sightings[:, :used] > 0) & in_range).long()
        tentative = (self.sightings > 0) & (self.sightings < self.confirm_sightings)
        expired = (tentative & (self.unseen > self.tentative_steps))[:, :used]
        keep = torch.ones(len(self.mean), n, dtype=self.state_dtype, device=self.mean.device)
        keep[:, self.map_start :] = (~expired).repeat_interleave(2, -1).to(self.state_dtype)
        self.mean[:, :n] *= keep
        self.first_map[:, :n] *= keep
        self.covariance[:, :n, :n] *= keep[:, :, None] * keep[:, None, :]
        self.sightings[:, : expired.shape[1]].masked_fill_(expired, 0)

    def _count_sightings(self, slots: torch.Tensor) -> None:
        """One more sighting (capped at ``confirm_sightings``) of each map slot in ``slots`` (B, K);
        the scratch slot M takes the observations that saw none."""
        seen = torch.zeros_like(self.sightings).scatter_(1, slots, 1).bool()
        self.sightings = torch.where(seen, (self.sightings + 1).clamp_max(self.confirm_sightings), self.sightings)
        self.unseen.masked_fill_(seen, 0)
        self.sightings[:, -1], self.unseen[:, -1] = 0, 0

    def _association_distances(self, z, n: int) -> torch.Tensor:
        """Squared Mahalanobis distance (B, K, U) of every observation to every used map slot of
        its env (inf for slots it does not use), with the joint pose-landmark covariance."""
        live, m = (n - self.map_start) // 2, self.map_start
        batch, k = z.shape[:2]
        if live == 0:
            return torch.zeros(batch, k, 0, dtype=z.dtype, device=z.device)
        pose = self.mean[:, None, :POSE]
        landmarks = self.mean[:, m : m + 2 * live].view(batch, live, 2)
        first = self.first_map[:, m : m + 2 * live].view(batch, live, 2)
        # (B, U, 2), (B, U, 2, 3), (B, U, 2, 2)
        z_hat, H_pose, H_landmark = self._linearised_observation(pose, landmarks, first)
        cov = self.covariance
        pose_block = cov[:, :POSE, :POSE]
        cross = cov[:, :POSE, m : m + 2 * live].reshape(batch, POSE, live, 2).permute(0, 2, 1, 3)  # (B, U, 3, 2)
        diagonal = torch.diagonal(
            cov[:, m : m + 2 * live, m : m + 2 * live].reshape(batch, live, 2, live, 2), dim1=1, dim2=3
        )
        landmark_block = diagonal.permute(0, 3, 1, 2)  # (B, U, 2, 2)
        HxP = H_pose @ pose_block[:, None]
        S = (
            HxP @ H_pose.transpose(-1, -2)
            + H_pose @ cross @ H_landmark.transpose(-1, -2)
            + H_landmark @ cross.transpose(-1, -2) @ H_pose.transpose(-1, -2)
            + H_landmark @ landmark_block @ H_landmark.transpose(-1, -2)
        )
        S = S + torch.diag(torch.tensor([self.range_var, self.bearing_var], dtype=z.dtype, device=z.device))
        s11, s12, s22 = S[..., 0, 0], S[..., 0, 1], S[..., 1, 1]
        innovation = (z[:, :, None, 0] - z_hat[:, None, :, 0], wrap_angle(z[:, :, None, 1] - z_hat[:, None, :, 1]))
        distance = mahalanobis_squared(innovation, (s11[:, None], s12[:, None], s22[:, None]))
        if self.tentative:  # a forgotten landmark leaves a hole
            used = self.sightings[:, :live] > 0
        else:
            used = torch.arange(live, device=z.device)[None, :] < self.slots_used[:, None]
        return distance.masked_fill(~used[:, None, :], math.inf)
