"""Each particle's landmark map (FastSLAM's per-particle EKFs, all particles of all envs at once):
the flat list of a scan's observations, their association to each particle's landmarks (by slot, or
by maximum likelihood under a gate pair), the landmark EKF updates, and the tentative landmarks of
nearest association. :class:`ParticleMaps` is that part of
:class:`~.filter.ParticleFilterLocaliser` (a mixin on the filter's state: ``poses``, ``landmarks``,
``slot_of``, ``slots_used``, ``sightings``, ``unseen`` and its settings)."""

from __future__ import annotations

import math
import warnings

import torch

from failsafe_nav.localisation import fastslam as fs
from failsafe_nav.localisation.range_bearing import innovation_covariance, mahalanobis_squared, predict_measurement
from failsafe_nav.localisation.uncertainty import CHI2_2DOF_99, CHI2_2DOF_9999
from failsafe_nav.sim.kinematics import wrap_angle


class ParticleMaps:
    """The per-particle landmark maps of :class:`~.filter.ParticleFilterLocaliser`."""

    def _observations(self, ranges, bearing, visible):
        """The flat list of the batch's N observations (env-major, slot order within an env):
        env (N,), slot (N,), range and bearing (N, 1), and each one's first sibling in its env."""
        env, slot = visible.nonzero_static(size=self._scan_count).T.contiguous().unbind(0)
        return env, slot, ranges[env, slot][:, None], bearing[env, slot][:, None], torch.searchsorted(env, env)

    def _targets(self, env, slot, poses, z_r, z_b, first_of_env):
        """Map slots (N, P) the observations go to, their validity, and the log-likelihood that a
        new landmark adds to its particle's weight (nearest association only, else None)."""
        p = self.num_particles
        if self.association == "known":
            target = self._map_slots(env, slot, first_of_env)[:, None].expand(-1, p)
            return target, torch.ones_like(target, dtype=torch.bool), None
        target, valid = self._associate(env, poses, z_r, z_b, first_of_env)
        new_loglik = -0.5 * CHI2_2DOF_99 - 0.5 * math.log(self.range_var * self.bearing_var) - math.log(2 * math.pi)
        return target, valid, new_loglik

    def _update_maps(self, env, target, valid, poses, z_r, z_b):
        """EKF-update (or initialise) the targeted landmarks of every particle from ``poses``
        (N, P, 3); returns the innovation log-likelihoods (N, P) and the new-landmark mask."""
        p = self.num_particles
        particle = torch.arange(p, device=env.device)[None, :]
        # flat row index of (env, particle, slot) in the (B * P * (M + 1), 5) view of the maps
        rows = ((env[:, None] * p + particle) * (self.num_slots + 1) + target).reshape(-1)
        flat = self.landmarks.view(-1, 5)
        stored = flat.index_select(0, rows).view(len(env), p, 5)  # (N, P, 5)
        merged, contribution, new = self._landmark_update(
            poses, stored, z_r, z_b, valid, self.range_var, self.bearing_var
        )
        flat.index_copy_(0, rows, merged.reshape(-1, 5))
        self.landmarks[..., -1, :] = 0.0
        return contribution, new

    def _forget_unconfirmed(self) -> None:
        """One more step unseen for every known landmark within the sensor range of its particle's
        pose; a tentative one unseen there for longer than the timeout is forgotten (its entries
        zeroed: unknown again, its slot free for the next new landmark)."""
        known = self.landmarks[..., 2] > 0
        gap = torch.linalg.vector_norm(self.landmarks[..., :2] - self.poses[:, :, None, :2], dim=-1)
        self.unseen += (known & (gap < self.sensor_range)).long()
        tentative = known & (self.sightings < self.confirm_sightings)
        expired = tentative & (self.unseen > self.tentative_steps)
        self.landmarks.masked_fill_(expired[..., None], 0.0)
        self.sightings.masked_fill_(expired, 0)
        self.unseen.masked_fill_(expired, 0)

    def _count_sightings(self, env, target, valid) -> None:
        """One more sighting (capped at ``confirm_sightings``) of each targeted slot (N, P) of each
        particle; a new landmark's slot (0 before) gets its first."""
        p, slots = self.num_particles, self.num_slots + 1
        particle = torch.arange(p, device=env.device)[None, :]
        rows = ((env[:, None] * p + particle) * slots + target).reshape(-1)  # invalid ones: the scratch slot
        seen = torch.zeros(self.sightings.numel(), dtype=torch.long, device=env.device)
        seen = seen.index_add_(0, rows, valid.reshape(-1).long()).view_as(self.sightings)  # no host read
        self.sightings = (self.sightings + seen).clamp_max(self.confirm_sightings)
        self.unseen.masked_fill_(seen > 0, 0)
        self.sightings[..., -1], self.unseen[..., -1] = 0, 0

    def _landmark_update(self, *args):
        """:func:`fastslam.landmark_update`, compiled when ``compile`` is set; if compilation fails
        (no C++ compiler, unsupported backend) the filter warns once and stays eager."""
        if self._compiled is not None:
            try:
                return self._compiled(*args)
            except Exception as err:  # noqa: BLE001  (any backend failure means: run eagerly)
                warnings.warn(
                    f"torch.compile of the particle-filter update failed ({type(err).__name__}: {err}); "
                    "running eagerly",
                    stacklevel=2,
                )
                self._compiled = None
        return fs.landmark_update(*args)

    @staticmethod
    def _rank_within_env(flags: torch.Tensor, first_of_env: torch.Tensor) -> torch.Tensor:
        """For flags over the flat observation list (N, ...), how many earlier observations of
        the same env are flagged (an exclusive cumulative count restarted at every env)."""
        exclusive = torch.cumsum(flags.long(), 0) - flags.long()
        return exclusive - exclusive[first_of_env]

    def _map_slots(self, env: torch.Tensor, slot: torch.Tensor, first_of_env: torch.Tensor) -> torch.Tensor:
        """Map slots (N,) of the observed env slots, allocating the next free ones on first sight."""
        mapped = self.slot_of[env, slot]
        first_sight = mapped < 0
        fresh = self.slots_used[env] + self._rank_within_env(first_sight, first_of_env)
        mapped = torch.where(first_sight, fresh, mapped)
        self.slot_of[env, slot] = mapped
        self.slots_used.index_add_(0, env, first_sight.long())
        return mapped

    def live_slots(self) -> int:
        """How many leading map slots any particle uses (the rest are empty)."""
        return int(self._live_slots_tensor())

    def _live_slots_tensor(self) -> torch.Tensor:
        if self.association == "known":
            return self.slots_used.max() if len(self.slots_used) else torch.zeros((), dtype=torch.long)
        if self.landmarks.numel() == 0:
            return torch.zeros((), dtype=torch.long)
        if self.tentative:  # a forgotten landmark leaves a hole: the highest known slot + 1
            seen = self.landmark_seen[..., :-1]
            return (seen * torch.arange(1, seen.shape[-1] + 1, device=seen.device)).amax()
        return self.landmark_seen[..., :-1].sum(-1).max()

    def _associate(self, env, poses, z_r, z_b, first_of_env):
        """Maximum-likelihood association of each observation to each particle's known landmarks.

        Returns target map slots (N, P) and validity; an observation matched by none (beyond the
        99.99% gate from each) opens the next free slot of its particle, an ambiguous one (between
        the 99% and 99.99% gates) and ones beyond the capacity go to the scratch slot."""
        live, m = self._live, self.num_slots  # as the step began: slots opened now are not candidates
        known = self.landmarks[env, :, :live]  # (N, P, U, 5)
        r_hat, b_hat, H = predict_measurement(poses[:, :, None, :], known[..., :2])
        S, _ = innovation_covariance(H, known[..., 2:], self.range_var, self.bearing_var)
        innovation = (z_r[..., None] - r_hat, wrap_angle(z_b[..., None] - b_hat))
        seen = known[..., 2] > 0
        distance = mahalanobis_squared(innovation, S).masked_fill(~seen, float("inf"))
        if live:
            best, match = distance.min(-1)
        else:
            best = torch.full(poses.shape[:2], float("inf"), device=poses.device)
            match = torch.zeros(poses.shape[:2], dtype=torch.long, device=poses.device)
        matched = best < CHI2_2DOF_99
        # a gate pair, as EKF-SLAM's: a new landmark only beyond the 99.99% gate from every known
        # one; in between the observation is ambiguous and goes nowhere rather than open a duplicate
        opening = best > CHI2_2DOF_9999
        rank = self._rank_within_env(opening, first_of_env)
        if self.tentative:  # the rank-th free slot, holes a forgotten landmark left first
            free_slots = ~self.landmark_seen[env, :, :-1]  # (N, P, M)
            order = torch.argsort((~free_slots).to(torch.int8), dim=-1, stable=True)
            free = torch.where(rank < free_slots.sum(-1), order.gather(-1, rank.clamp_max(m - 1)[..., None])[..., 0], m)
        else:
            free = seen.sum(-1) + rank
        target = torch.where(matched, match, torch.where(opening & (free < m), free, m))
        return target, target < m
