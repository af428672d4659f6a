"""Rao-Blackwellized particle filter (FastSLAM 1.0) localiser, vectorised over envs x particles x landmarks."""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from torchrl.data import Unbounded

from failsafe_nav.localisation import fastslam as fs
from failsafe_nav.localisation.base import Localiser

CHI2_2DOF_99 = 9.21  # Mahalanobis gate for nearest-neighbour association


class ParticleFilterLocaliser(Localiser):
    """FastSLAM 1.0: ``num_particles`` pose hypotheses per env, each with its own map of
    landmark Gaussians (mean in m, 2x2 covariance in m^2) refined by per-landmark EKFs.

    Landmarks are not known in advance: each is initialised from its first observation. Data
    association is by landmark slot (``association="known"``) or by maximum likelihood with a
    Mahalanobis gate (``"nearest"``; a new landmark when none passes). Motion samples each
    particle from ``odometry`` with the filter's assumed noise ``v_std`` (m/s), ``w_std`` (rad/s);
    weights come from the innovation likelihood (``range_std`` m, ``bearing_std`` rad) of
    already-known landmarks, so with nothing in range they do not change: the filter coasts on
    odometry, as the paper describes. Resampling (systematic, stratified or multinomial) when the
    effective sample size drops below ``resample_threshold * num_particles``.

    Writes ``pose_estimate`` (weighted mean, circular mean heading), ``pose_uncertainty`` (B, 1,
    m: sqrt of the trace of the weighted position covariance) and ``effective_sample_size`` (B, 1).
    State (buffers, batch first): ``poses`` (B, P, 3), ``log_weights`` (B, P) and ``landmarks``
    (B, P, M + 1, 5): per slot the mean (x, y) and covariance (a, b, c) packed together so that
    a resampling or an update moves one tensor; a slot is known iff its variance ``a`` > 0. Views:
    ``landmark_means``, ``landmark_covariances``, ``landmark_seen``.
    :meth:`estimated_landmarks` gives each env's map from its most likely particle.
    """

    def __init__(
        self,
        num_particles: int = 100,
        dt: float = 0.25,
        v_std: float = 0.05,
        w_std: float = 0.05,
        range_std: float = 0.05,
        bearing_std: float = 0.02,
        resample_threshold: float = 0.5,
        resampling: str = "systematic",
        association: str = "known",
        max_landmarks: int = 0,
        initial_position_std: float = 0.0,
        initial_heading_std: float = 0.0,
        seed: int = 0,
    ):
        super().__init__()
        if association not in ("known", "nearest"):
            raise ValueError(f"association must be 'known' or 'nearest', got {association!r}")
        fs.resampling_positions(resampling, torch.zeros(1, 1))  # fail early on a bad scheme name
        self.num_particles, self.dt = int(num_particles), float(dt)
        self.v_std, self.w_std = float(v_std), float(w_std)
        self.range_var, self.bearing_var = float(range_std) ** 2, float(bearing_std) ** 2
        self.resample_threshold, self.resampling, self.association = float(resample_threshold), resampling, association
        self.max_landmarks = int(max_landmarks)
        self.initial_position_std, self.initial_heading_std = float(initial_position_std), float(initial_heading_std)
        self.seed = int(seed)
        self.rng: torch.Generator | None = None
        for name, shape in (("poses", (0, 0, 3)), ("log_weights", (0, 0)), ("landmarks", (0, 0, 0, 5))):
            self.register_buffer(name, torch.zeros(shape), persistent=False)

    def extra_specs(self):
        return {"pose_uncertainty": Unbounded((1,)), "effective_sample_size": Unbounded((1,))}

    # -- state -----------------------------------------------------------------------------
    def _initialised(self, batch: int) -> bool:
        return self.poses.shape[0] == batch

    def _allocate(self, batch: int, slots: int, device: torch.device) -> None:
        p = self.num_particles
        self.rng = torch.Generator(device=device).manual_seed(self.seed)
        self.poses = torch.zeros(batch, p, 3, device=device)
        self.log_weights = torch.full((batch, p), -math.log(p), device=device)
        # one scratch slot at the end absorbs writes that must go nowhere
        self.landmarks = torch.zeros(batch, p, slots + 1, 5, device=device)

    @property
    def num_slots(self) -> int:
        return self.landmarks.shape[-2] - 1

    @property
    def landmark_means(self) -> torch.Tensor:
        return self.landmarks[..., :2]

    @property
    def landmark_covariances(self) -> torch.Tensor:
        return self.landmarks[..., 2:]

    @property
    def landmark_seen(self) -> torch.Tensor:
        return self.landmarks[..., 2] > 0

    def initialise(self, rows, start_pose, tensordict):
        batch = tensordict.batch_size[0]
        if not self._initialised(batch):
            observed = tensordict.get("landmark_range").shape[-1]
            self._allocate(batch, self.max_landmarks or observed, start_pose.device)
        n, p = len(rows), self.num_particles
        poses = start_pose[:, None, :].expand(n, p, 3).clone()
        if self.initial_position_std > 0 or self.initial_heading_std > 0:
            noise = torch.randn(n, p, 3, generator=self.rng, device=poses.device)
            scale = torch.tensor([self.initial_position_std] * 2 + [self.initial_heading_std], device=poses.device)
            poses = poses + noise * scale
        self.poses[rows] = poses
        self.log_weights[rows] = -math.log(p)
        self.landmarks[rows] = 0.0

    # -- one filter step ---------------------------------------------------------------------
    def update(self, tensordict: TensorDictBase) -> None:
        batch, p = self.poses.shape[:2]
        noise = torch.randn(batch, p, 2, generator=self.rng, device=self.poses.device)
        uniforms = torch.rand(batch, p, generator=self.rng, device=self.poses.device)
        self.step(*(tensordict.get(k) for k in ("odometry", "landmark_range", "landmark_bearing", "landmark_visible")),
                  noise, uniforms)

    def step(self, odometry, rng, bearing, visible, noise, uniforms) -> None:
        """One deterministic filter step given its random draws: motion ``noise`` (B, P, 2)
        standard normals and resampling ``uniforms`` (B, P) in [0, 1)."""
        self.poses = fs.sample_motion(self.poses, odometry, noise, self.v_std, self.w_std, self.dt)
        gained = self.measurement_update(rng, bearing, visible)
        self.log_weights = fs.normalise_log_weights(self.log_weights + gained)
        self.resample(uniforms)

    def measurement_update(self, rng: torch.Tensor, bearing: torch.Tensor, visible: torch.Tensor) -> torch.Tensor:
        """Update the maps with this scan; return each particle's log-likelihood gain (B, P)."""
        batch, p = self.poses.shape[:2]
        count = int(visible.sum(-1).max()) if visible.numel() else 0
        if count == 0:
            return torch.zeros(batch, p, device=self.poses.device)
        # Compact to the observed slots, in slot order: work scales with what was seen.
        observed = torch.argsort((~visible).to(torch.int8), dim=-1, stable=True)[:, :count]  # (B, K)
        valid = visible.gather(1, observed)
        z_range, z_bearing = rng.gather(1, observed), bearing.gather(1, observed)
        poses = self.poses[:, :, None, :]
        if self.association == "known":
            target = observed[:, None, :].expand(batch, p, count)
            valid = valid[:, None, :].expand(batch, p, count)
            target = torch.where(valid, target, self.num_slots)
            new_loglik = None
        else:
            target, valid = self._associate(poses, z_range, z_bearing, valid)
            new_loglik = -0.5 * CHI2_2DOF_99 - 0.5 * math.log(self.range_var * self.bearing_var) - math.log(2 * math.pi)

        index = target[..., None].expand(-1, -1, -1, 5)
        stored = self.landmarks.gather(2, index)  # (B, P, K, 5)
        means, cov = stored[..., :2], stored[..., 2:]
        seen = cov[..., 0] > 0
        z_r, z_b = z_range[:, None, :], z_bearing[:, None, :]

        r_hat, b_hat, H = fs.predict_measurement(poses, means)
        S, P = fs.innovation_covariance(H, cov, self.range_var, self.bearing_var)
        innovation = (z_r - r_hat, fs.wrap_angle(z_b - b_hat))
        updated_means, updated_cov = fs.ekf_update(means, cov, innovation, S, P)
        loglik = fs.gaussian_log_likelihood(innovation, S)
        fresh_means, fresh_cov = fs.initialise_landmark(poses, z_r, z_b, self.range_var, self.bearing_var)

        known = valid & seen
        new = valid & ~seen
        updated = torch.where(known[..., None], torch.cat([updated_means, updated_cov], -1), stored)
        updated = torch.where(new[..., None], torch.cat([fresh_means, fresh_cov], -1), updated)
        self.landmarks.scatter_(2, index, updated)
        self.landmarks[..., -1, :] = 0.0

        gained = torch.where(known, loglik, torch.zeros_like(loglik))
        if new_loglik is not None:
            gained = gained + torch.where(new, new_loglik, 0.0)
        return gained.sum(-1)

    def _associate(self, poses, z_range, z_bearing, valid):
        """Maximum-likelihood association of K observations to each particle's M landmarks.

        Returns target slots (B, P, K) and validity; unmatched observations open the next free
        slots of their particle, and ones beyond its capacity go to the scratch slot."""
        batch, p = self.poses.shape[:2]
        k, m = z_range.shape[1], self.num_slots
        means = self.landmarks[:, :, None, :m, :2]  # (B, P, 1, M, 2)
        cov = self.landmarks[:, :, None, :m, 2:]
        r_hat, b_hat, H = fs.predict_measurement(poses[..., None, :], means)
        S, _ = fs.innovation_covariance(H, cov, self.range_var, self.bearing_var)
        innovation = (z_range[:, None, :, None] - r_hat, fs.wrap_angle(z_bearing[:, None, :, None] - b_hat))
        distance = fs.mahalanobis_squared(innovation, S)  # (B, P, K, M)
        seen = self.landmark_seen[..., :m]
        distance = distance.masked_fill(~seen[:, :, None, :], float("inf"))
        best, match = distance.min(-1)
        valid = valid[:, None, :].expand(batch, p, k)
        matched = valid & (best < CHI2_2DOF_99)
        opening = valid & ~matched
        free = seen.sum(-1, keepdim=True) + torch.cumsum(opening.long(), -1) - 1
        target = torch.where(matched, match, torch.where(opening & (free < m), free, m))
        return target, valid & (target < m)

    def resample(self, uniforms: torch.Tensor) -> None:
        """Resample the envs whose effective sample size fell below the threshold. Each new
        particle gets its own copy of its ancestor's map (a gather, never a view)."""
        p = self.num_particles
        ess = fs.effective_sample_size(self.log_weights)
        rows = (ess < self.resample_threshold * p).nonzero().squeeze(-1)
        if len(rows) == 0:
            return
        if len(rows) == len(ess):  # every env: plain gathers, no row indexing
            ancestors = fs.resample_indices(self.log_weights, fs.resampling_positions(self.resampling, uniforms))
            self.poses = self.poses.gather(1, ancestors[..., None].expand(-1, -1, 3))
            self.landmarks = self.landmarks.gather(1, ancestors[..., None, None].expand(-1, -1, *self.landmarks.shape[2:]))
            self.log_weights = torch.full_like(self.log_weights, -math.log(p))
            return
        positions = fs.resampling_positions(self.resampling, uniforms[rows])
        ancestors = fs.resample_indices(self.log_weights[rows], positions)  # (R, P)
        self.poses[rows] = self.poses[rows].gather(1, ancestors[..., None].expand(-1, -1, 3))
        self.landmarks[rows] = self.landmarks[rows].gather(1, ancestors[..., None, None].expand(-1, -1, *self.landmarks.shape[2:]))
        self.log_weights[rows] = -math.log(p)

    # -- outputs -------------------------------------------------------------------------------
    def outputs(self, tensordict):
        estimate, spread = fs.weighted_pose(self.poses, self.log_weights)
        return {
            self.out_key: estimate,
            "pose_uncertainty": spread[:, None],
            "effective_sample_size": fs.effective_sample_size(self.log_weights)[:, None],
        }

    def estimated_landmarks(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Each env's map from its most likely particle: means (B, M, 2) and seen mask (B, M)."""
        best = self.log_weights.argmax(-1)
        rows = torch.arange(len(best), device=best.device)
        best_map = self.landmarks[rows, best, :-1]
        return best_map[..., :2], best_map[..., 2] > 0
