"""The particle filter: motion, the FastSLAM 1.0 and 2.0 steps, the weights, resampling and the
estimate, over the per-particle maps of :mod:`.maps`."""

from __future__ import annotations

import math
from typing import Annotated

import torch
from tensordict import TensorDictBase
from torchrl.data import Unbounded

from failsafe_nav.arguments import at_least, checked, non_negative, one_of, positive, probability
from failsafe_nav.localisation import fastslam as fs
from failsafe_nav.localisation.base import Localiser, landmark_slots
from failsafe_nav.localisation.particle_filter.maps import ParticleMaps
from failsafe_nav.localisation.range_bearing import innovation_covariance, predict_measurement
from failsafe_nav.localisation.uncertainty import largest_std
from failsafe_nav.sim.kinematics import control_jacobian_entries, unicycle_step, wrap_angle

PROPOSALS = ("fastslam1", "fastslam2")


class ParticleFilterLocaliser(ParticleMaps, Localiser):
    """FastSLAM: ``num_particles`` pose hypotheses per env, each with its own map of
    landmark Gaussians (mean in m, 2x2 covariance in m^2) refined by per-landmark EKFs.

    Landmarks are not known in advance: each is initialised from its first observation. Data
    association is by landmark slot (``association="known"``) or by maximum likelihood with a
    Mahalanobis gate pair (``"nearest"``: a match within the 99% gate, a new landmark only beyond
    the 99.99% gate from every known one, the ambiguous readings in between unused; as in EKF-SLAM a
    new landmark is tentative until its ``confirm_sightings``-th sighting, and forgotten when unseen
    for ``tentative_timeout`` s while within ``sensor_range`` m of its particle's pose, so a far
    outlier leaves no landmark behind). Motion samples each
    particle from ``odometry`` with the filter's assumed noise ``v_std`` (m/s), ``w_std`` (rad/s),
    both times ``motion_noise_scale``; weights come from the innovation likelihood (``range_std``
    m, ``bearing_std`` rad) of already-known landmarks, so with nothing in range they do not
    change: the filter coasts on odometry, as the paper describes. ``proposal="fastslam2"``
    draws each particle's control noise from the Gaussian that also includes this step's
    observations of its known landmarks, linearised at the noise-free motion, and weights it by
    the joint marginal likelihood of those observations (Montemerlo et al. 2003). Resampling
    (systematic, stratified or multinomial) when the effective sample size drops below
    ``resample_threshold * num_particles``.

    Writes ``pose_estimate`` (weighted mean, circular mean heading), ``pose_covariance`` (B, 3,
    3: the weighted particle covariance, heading residuals wrapped about the circular mean),
    ``effective_sample_size`` (B, 1) and ``effective_sample_fraction`` (B, 1, ESS / P).
    State (buffers, batch first): ``poses`` (B, P, 3), ``log_weights`` (B, P) and ``landmarks``
    (B, P, M + 1, 5): per slot the mean (x, y) and covariance (a, b, c) packed together so that
    a resampling or an update moves one tensor; a slot is known iff its variance ``a`` > 0. Views:
    ``landmark_means``, ``landmark_covariances``, ``landmark_seen``.
    :meth:`estimated_landmarks` gives each env's map from its most likely particle.
    """

    RUNTIME_STATE = ("rng", "poses", "log_weights", "landmarks", "slot_of", "slots_used", "sightings", "unseen")

    @checked
    def __init__(
        self,
        num_particles: Annotated[int, at_least(1)] = 100,
        dt: Annotated[float, positive()] = 0.25,  # s
        v_std: float = 0.05,
        w_std: float = 0.05,
        range_std: float = 0.05,
        bearing_std: float = 0.02,
        resample_threshold: Annotated[float, probability()] = 0.5,
        resampling: Annotated[str, one_of("systematic", "stratified", "multinomial")] = "systematic",
        association: Annotated[str, one_of("known", "nearest")] = "known",
        max_landmarks: Annotated[int, at_least(0)] = 0,
        initial_position_std: Annotated[float, non_negative()] = 0.0,
        initial_heading_std: Annotated[float, non_negative()] = 0.0,
        seed: int = 0,
        compile: bool = False,
        proposal: Annotated[str, one_of(*PROPOSALS)] = "fastslam2",
        motion_noise_scale: Annotated[float, non_negative()] = 1.25,
        sync_free: bool | None = None,
        confirm_sightings: Annotated[int, at_least(1)] = 3,
        tentative_timeout: Annotated[float, positive()] = 2.0,
        sensor_range: Annotated[float, positive()] = 5.0,
    ):
        super().__init__()
        fs.resampling_positions(resampling, torch.zeros(1, 1))  # fail early on a bad scheme name
        self.num_particles, self.dt = int(num_particles), float(dt)
        self.proposal = proposal
        self.sync_free = sync_free
        self.v_std, self.w_std = float(v_std) * motion_noise_scale, float(w_std) * motion_noise_scale
        self.range_var, self.bearing_var = float(range_std) ** 2, float(bearing_std) ** 2
        self.resample_threshold, self.resampling, self.association = float(resample_threshold), resampling, association
        self.max_landmarks = int(max_landmarks)
        self.initial_position_std, self.initial_heading_std = float(initial_position_std), float(initial_heading_std)
        self.seed = int(seed)
        self.confirm_sightings = int(confirm_sightings)
        self.tentative_steps = math.floor(float(tentative_timeout) / self.dt + 1e-9)  # unseen longer: forgotten
        self.tentative = association == "nearest" and self.confirm_sightings > 1
        self.sensor_range = float(sensor_range)
        self.rng: torch.Generator | None = None
        # Fuses the ~150 elementwise kernels of the update (about 3x faster on a CPU) at the
        # price of ~30 s of compilation in the first step.
        self._compiled = torch.compile(fs.landmark_update, dynamic=True) if compile else None
        for name, shape in (("poses", (0, 0, 3)), ("log_weights", (0, 0)), ("landmarks", (0, 0, 0, 5))):
            self.register_buffer(name, torch.zeros(shape), persistent=False)
        # known association: env landmark slot -> map slot, allocated on first sight, so the
        # used map slots form a prefix and resampling copies only that prefix
        self.register_buffer("slot_of", torch.zeros(0, 0, dtype=torch.long), persistent=False)
        self.register_buffer("slots_used", torch.zeros(0, dtype=torch.long), persistent=False)
        # tentative landmarks (nearest association): per particle and slot, sightings (capped at
        # confirm_sightings; 0 where unknown) and steps unseen within the sensor range since the last
        self.register_buffer("sightings", torch.zeros(0, 0, 0, dtype=torch.long), persistent=False)
        self.register_buffer("unseen", torch.zeros(0, 0, 0, dtype=torch.long), persistent=False)

    @classmethod
    def memory_per_env(cls, cfg):
        """Per particle: landmark means and covariances (5 floats) and a seen flag per slot, pose, weight."""
        slots = landmark_slots(cfg)
        particle = (slots + 1) * (5 * 4 + 1) + 4 * 4
        particles = cfg.localiser.num_particles
        return "particle filter", particles * particle, f"localiser.num_particles={particles} x {slots} landmark slots"

    def reseed(self, seed: int) -> None:
        """Restart the filter's random stream (motion noise, resampling draws) from ``seed``."""
        self.seed = int(seed)
        if self.rng is not None:
            self.rng.manual_seed(self.seed)

    def extra_specs(self):
        return {"effective_sample_size": Unbounded((1,)), "effective_sample_fraction": Unbounded((1,))}

    # -- state -----------------------------------------------------------------------------
    def _allocate(self, batch: int, slots: int, device: torch.device) -> None:
        p = self.num_particles
        self.rng = torch.Generator(device=device).manual_seed(self.seed)
        self.poses = torch.zeros(batch, p, 3, device=device)
        self.log_weights = torch.full((batch, p), -math.log(p), device=device)
        # one scratch slot at the end absorbs writes that must go nowhere
        self.landmarks = torch.zeros(batch, p, slots + 1, 5, device=device)
        self.slot_of = torch.full((batch, slots), -1, dtype=torch.long, device=device)
        self.slots_used = torch.zeros(batch, dtype=torch.long, device=device)
        tracked = slots + 1 if self.tentative else 0
        self.sightings = torch.zeros(batch, p, tracked, dtype=torch.long, device=device)
        self.unseen = torch.zeros(batch, p, tracked, dtype=torch.long, device=device)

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

    def allocate(self, batch, tensordict, device):
        observed = tensordict.get("landmark_range").shape[-1]
        self._allocate(batch, self.max_landmarks or observed, device)

    def initialise(self, rows, start_pose, tensordict):
        n, p = len(rows), self.num_particles
        poses = start_pose[:, None, :].expand(n, p, 3).clone()
        if self.initial_position_std > 0 or self.initial_heading_std > 0:
            noise = torch.randn(n, p, 3, generator=self.rng, device=poses.device)
            scale = torch.tensor([self.initial_position_std] * 2 + [self.initial_heading_std], device=poses.device)
            poses = poses + noise * scale
        self.poses[rows] = poses
        self.log_weights[rows] = -math.log(p)
        self.landmarks[rows] = 0.0
        self.slot_of[rows] = -1
        self.slots_used[rows] = 0
        self.sightings[rows] = 0
        self.unseen[rows] = 0

    # -- one filter step ---------------------------------------------------------------------
    def update(self, tensordict: TensorDictBase) -> None:
        batch, p = self.poses.shape[:2]
        noise = torch.randn(batch, p, 2, generator=self.rng, device=self.poses.device)
        uniforms = torch.rand(batch, p, generator=self.rng, device=self.poses.device)
        self.step(
            *(tensordict.get(k) for k in ("odometry", "landmark_range", "landmark_bearing", "landmark_visible")),
            noise,
            uniforms,
        )

    def step(self, odometry, ranges, bearing, visible, noise, uniforms) -> None:
        """One deterministic filter step given its random draws: motion ``noise`` (B, P, 2)
        standard normals and resampling ``uniforms`` (B, P) in [0, 1).

        One host read per step, of three integers: the batch's observation count (the flat
        list's length, so ``nonzero_static`` needs no sync), the map slots in use and the most
        landmarks one env sees (their sum bounds the slots in use after the step)."""
        if self.tentative and len(visible):
            self._forget_unconfirmed()
        if len(visible):
            count, live, most = torch.stack([visible.sum(), self._live_slots_tensor(), visible.sum(-1).max()]).tolist()
        else:
            count, live, most = 0, 0, 0
        self._scan_count, self._live, self._live_bound = count, live, min(self.num_slots, live + most)
        if self.proposal == "fastslam1":
            self.poses = fs.sample_motion(self.poses, odometry, noise, self.v_std, self.w_std, self.dt)
            gained = self.measurement_update(ranges, bearing, visible)
        else:
            gained = self.fastslam2_update(odometry, ranges, bearing, visible, noise)
        self.log_weights = fs.normalise_log_weights(self.log_weights + gained)
        self.resample(uniforms, self._live_bound)

    def measurement_update(self, ranges: torch.Tensor, bearing: torch.Tensor, visible: torch.Tensor) -> torch.Tensor:
        """Update the maps with this scan; return each particle's log-likelihood gain (B, P).

        Works on the flat list of the N observations of the whole batch, so the cost is N x P
        whatever the spread of landmark counts over envs.
        """
        batch, p = self.poses.shape[:2]
        gained = torch.zeros(batch, p, device=self.poses.device)
        if self._scan_count == 0:
            return gained
        env, slot, z_r, z_b, first_of_env = self._observations(ranges, bearing, visible)
        poses = self.poses[env]  # (N, P, 3)
        target, valid, new_loglik = self._targets(env, slot, poses, z_r, z_b, first_of_env)
        contribution, new = self._update_maps(env, target, valid, poses, z_r, z_b)
        if new_loglik is not None:
            contribution = contribution + torch.where(new, new_loglik, 0.0)
        if self.tentative:
            self._count_sightings(env, target, valid)
        return gained.index_add_(0, env, contribution)

    def fastslam2_update(self, odometry, ranges, bearing, visible, noise) -> torch.Tensor:
        """FastSLAM 2.0: move every particle by control noise drawn from the proposal that includes
        this step's observations of its known landmarks, then update its map; return each
        particle's log weight gain (B, P): the joint marginal likelihood of those observations
        (and, with nearest association, the new-landmark term)."""
        batch, p = self.poses.shape[:2]
        v, w = odometry[:, None, 0].expand(batch, p), odometry[:, None, 1].expand(batch, p)
        predicted = unicycle_step(self.poses, v, w, self.dt)
        # per particle, summed over its known observations: information (3), eta (2), quad, log det S, count
        terms = torch.zeros(batch, p, 8, device=self.poses.device)
        observed = self._scan_count > 0
        if observed:
            env, slot, z_r, z_b, first_of_env = self._observations(ranges, bearing, visible)
            target, valid, new_loglik = self._targets(env, slot, predicted[env], z_r, z_b, first_of_env)
            particle = torch.arange(p, device=env.device)[None, :]
            stored = self.landmarks[env[:, None], particle, target]  # (N, P, 5)
            known = valid & (stored[..., 2] > 0)
            r_hat, b_hat, H = predict_measurement(predicted[env], stored[..., :2])
            S, _ = innovation_covariance(H, stored[..., 2:], self.range_var, self.bearing_var)
            innovation = (z_r - r_hat, wrap_angle(z_b - b_hat))
            V, _, _, _ = control_jacobian_entries(self.poses, v, w, self.dt)
            A = fs.noise_jacobian(H, tuple(entry[env] for entry in V), self.dt)
            share = torch.cat(
                [fs.proposal_terms(A, innovation, S), torch.ones_like(z_r.expand_as(r_hat))[..., None]], -1
            )
            terms.index_add_(0, env, torch.where(known[..., None], share, 0.0))
        information, eta, quad, log_det, count = terms.split([3, 2, 1, 1, 1], -1)
        draw, explained, log_det_proposal = fs.sample_proposal(information, eta, self.v_std**2, self.w_std**2, noise)
        self.poses = unicycle_step(self.poses, v + draw[..., 0], w + draw[..., 1], self.dt)
        gained = (
            -0.5 * (quad[..., 0] - explained)
            - 0.5 * (log_det[..., 0] + log_det_proposal)
            - count[..., 0] * math.log(2 * math.pi)
        )
        if observed:
            _, new = self._update_maps(env, target, valid, self.poses[env], z_r, z_b)
            if new_loglik is not None:
                gained = gained.index_add_(0, env, torch.where(new, new_loglik, 0.0))
            if self.tentative:
                self._count_sightings(env, target, valid)
        return gained

    def resample(self, uniforms: torch.Tensor, live: int | None = None) -> None:
        """Resample the envs whose effective sample size fell below the threshold. Each new
        particle gets its own copy of its ancestor's map (a gather, never a view). ``live``: a
        bound on the map slots in use (read when not given).

        Two paths with the same result (tested): on a GPU (``sync_free``) every env's ancestors
        with the identity where it does not resample, a mask and no count read back; on the CPU,
        where a read costs nothing, only the resampling rows (fewer gathers)."""
        p = self.num_particles
        ess = fs.effective_sample_size(self.log_weights)
        resampling = ess < self.resample_threshold * p  # (B,)
        if self._sync_free():
            drawn = fs.resample_indices(self.log_weights, fs.resampling_positions(self.resampling, uniforms))
            identity = torch.arange(p, device=ess.device).expand(len(ess), p)
            self._copy_from_ancestors(torch.where(resampling[:, None], drawn, identity), live)
            self.log_weights = torch.where(resampling[:, None], -math.log(p), self.log_weights)
            return
        rows = resampling.nonzero().squeeze(-1)
        if len(rows) == 0:
            return
        live = self.live_slots()
        if 4 * len(rows) >= len(ess):
            # many envs resample: one gather over the whole batch, identity ancestors elsewhere
            ancestors = torch.arange(p, device=ess.device).expand(len(ess), p).clone()
            ancestors[rows] = fs.resample_indices(
                self.log_weights[rows], fs.resampling_positions(self.resampling, uniforms[rows])
            )
            self._copy_from_ancestors(ancestors, live)
            self.log_weights[rows] = -math.log(p)
            return
        positions = fs.resampling_positions(self.resampling, uniforms[rows])
        ancestors = fs.resample_indices(self.log_weights[rows], positions)  # (R, P)
        self.poses[rows] = self.poses[rows].gather(1, ancestors[..., None].expand(-1, -1, 3))
        if live:
            prefix = self.landmarks[rows, :, :live]
            self.landmarks[rows, :, :live] = prefix.gather(1, ancestors[..., None, None].expand(-1, -1, live, 5))
            if self.tentative:
                for name in ("sightings", "unseen"):
                    counts = getattr(self, name)
                    counts[rows, :, :live] = counts[rows, :, :live].gather(1, ancestors[..., None].expand(-1, -1, live))
        self.log_weights[rows] = -math.log(p)

    def _copy_from_ancestors(self, ancestors: torch.Tensor, live: int | None) -> None:
        """Every particle takes the pose and map prefix (``live`` slots) of its ancestor (B, P)."""
        live = self.live_slots() if live is None else live
        self.poses = self.poses.gather(1, ancestors[..., None].expand(-1, -1, 3))
        if live:
            self.landmarks[:, :, :live] = self.landmarks[:, :, :live].gather(
                1, ancestors[..., None, None].expand(-1, -1, live, 5)
            )
            if self.tentative:
                for name in ("sightings", "unseen"):
                    counts = getattr(self, name)
                    counts[:, :, :live] = counts[:, :, :live].gather(1, ancestors[..., None].expand(-1, -1, live))

    def _sync_free(self) -> bool:
        """Whether to avoid host reads: ``sync_free`` as given, else on any device but the CPU."""
        return self.sync_free if self.sync_free is not None else self.poses.device.type != "cpu"

    # -- outputs -------------------------------------------------------------------------------
    def outputs(self, tensordict):
        estimate, covariance = fs.weighted_pose(self.poses, self.log_weights)
        ess = fs.effective_sample_size(self.log_weights)[:, None]
        return {
            self.out_key: estimate,
            self.covariance_key: covariance,
            "effective_sample_size": ess,
            "effective_sample_fraction": ess / self.num_particles,
        }

    def particle_poses(self) -> torch.Tensor:
        return self.poses

    def estimated_landmarks(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Each env's map from its most likely particle: means (B, M, 2) and known mask (B, M),
        in map-slot order (with known association, ``slot_of`` maps env slots to map slots)."""
        best = self.log_weights.argmax(-1)
        rows = torch.arange(len(best), device=best.device)
        best_map = self.landmarks[rows, best, :-1]
        known = best_map[..., 2] > 0
        if self.tentative:  # the confirmed landmarks: a tentative one is not yet part of the map
            known = known & (self.sightings[rows, best, :-1] >= self.confirm_sightings)
        return best_map[..., :2], known

    def estimated_landmark_spread(self) -> torch.Tensor:
        """Each map slot's largest position standard deviation (B, M) in m, in the most likely
        particle's map (:meth:`estimated_landmarks`'; 0 for an unknown slot)."""
        best = self.log_weights.argmax(-1)
        covariance = self.landmarks[torch.arange(len(best), device=best.device), best, :-1, 2:]
        return largest_std(covariance[..., 0], covariance[..., 1], covariance[..., 2])
