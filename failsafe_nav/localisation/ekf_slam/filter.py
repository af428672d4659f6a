"""The EKF-SLAM filter: prediction, the joint correction and the landmarks' addition, over the state
its association (:mod:`.association`) keeps; the package docstring describes the method."""

from __future__ import annotations

import math
from typing import Annotated

import torch
from tensordict import TensorDictBase

from failsafe_nav.arguments import at_least, checked, non_negative, one_of, positive
from failsafe_nav.devices import host_reads_are_free
from failsafe_nav.localisation.base import Localiser, landmark_slots
from failsafe_nav.localisation.ekf_slam.association import LandmarkAssociation
from failsafe_nav.localisation.ekf_slam.gaussian import POSE, joint_innovation, joseph_update, landmark_columns
from failsafe_nav.localisation.ekf_slam.observability import observability_constrained
from failsafe_nav.localisation.range_bearing import inverse_observation, mahalanobis_squared, observation_model
from failsafe_nav.localisation.uncertainty import CHI2_2DOF_9999, largest_std
from failsafe_nav.sim.kinematics import unicycle_jacobians, unicycle_step, wrap_angle

BIAS = 2  # state entries of the relative odometry bias (v, w), where the filter estimates it
VARIANCE_FLOOR = 1e-10  # m^2, rad^2: a noise-free sensor model would make the innovation covariance singular
JACOBIANS = ("standard", "first_estimates", "observability_constrained")


class EKFSLAMLocaliser(LandmarkAssociation, Localiser):
    """Batched EKF-SLAM: per env a Gaussian over the pose and every landmark it has seen.

    Motion with the filter's assumed odometry noise ``v_std`` (m/s), ``w_std`` (rad/s), both
    times ``motion_noise_scale``; range-bearing measurements with ``range_std`` (m),
    ``bearing_std`` (rad). Association by landmark slot (``"known"``) or by maximum likelihood
    with a gate pair on each pair's joint innovation covariance (``"nearest"``): one to one
    within a scan under the chi-square 99% gate, a new landmark only beyond the 99.99% gate from
    every mapped one, and the ambiguous observations in between dropped, so that the true
    matches an overconfident filter turns away do not become duplicates. Under nearest association
    a new landmark enters the state at its first sighting (so the sightings from a well-known pose
    anchor the map) but is tentative until its ``confirm_sightings``-th (1: confirmed at once, as
    before): a tentative landmark that goes unseen for ``tentative_timeout`` s while its estimate
    lies within ``sensor_range`` m of the pose estimate (where it should have been seen) is
    marginalised out (its rows and columns dropped, which is exact for a Gaussian) and its slot
    reused, so a far outlier (a single false return) leaves no landmark behind, while a landmark
    glimpsed once at the edge of the range is kept until the robot comes back.
    ``max_landmarks`` map slots per env (0 = the env's slot count);
    landmarks beyond it are ignored. ``jacobians``: ``"observability_constrained"`` (OC-EKF, the
    default, see the module docstring), ``"first_estimates"`` (FEJ-EKF) or ``"standard"``
    (linearised at the current estimates, the default before OC-EKF); under the first two a
    landmark's first estimate moves to its current one once they are ``reanchor_distance`` m
    apart (0 = never). Known association drops a reading whose squared Mahalanobis distance to
    its landmark exceeds ``outlier_gate`` (chi-square, 2 dof; 18.42 = 99.99%, 0 = never), a false
    return with the right id. ``odometry_bias_std`` > 0 adds the relative bias ``b`` of the
    executed (v, w) over the commanded one (executed = commanded (1 + b), constant over an episode,
    prior N(0, ``odometry_bias_std``^2) for each) to the state, estimated with the map: the
    odometry-calibration remedy for a wheel-speed bias, which process noise covers only by making
    the filter underconfident everywhere else. ``position_noise_std`` (m/sqrt(s)) adds isotropic
    position noise each step for motion the unicycle model cannot explain (an integrator that is
    not the exact arc). The state is kept in ``dtype`` (float64 by default: a
    100-entry covariance in float32 loses definiteness over long runs); outputs are float32.

    Writes ``pose_estimate`` and ``pose_covariance`` (the pose block of the state covariance).
    State (buffers, batch first): ``mean`` (B, n), ``covariance`` (B, n, n) with
    n = 3 (+ 2 for the bias) + 2 (M + 1) (one spare slot absorbs writes that must go nowhere), ``slot_of``
    (B, L) env landmark slot -> map slot (known association), ``slots_used`` (B,); for FEJ also
    ``prior_pose`` (B, 3), the pose predicted at the last step, and ``first_map`` (B, n), each
    landmark's first estimate in the state's layout; ``dropped`` (B,), the observations dropped
    this episode (ambiguous under nearest association, outliers under known); with tentative
    landmarks ``sightings`` (B, M + 1) per map slot (0: free, capped at ``confirm_sightings``; the
    last column absorbs writes) and ``unseen`` (B, M + 1) steps in range since the slot's last sighting. Then
    map slots may have holes and ``slots_used`` is the used prefix (the highest used slot + 1).
    """

    RUNTIME_STATE = (
        "mean",
        "covariance",
        "slot_of",
        "slots_used",
        "prior_pose",
        "first_map",
        "dropped",
        "sightings",
        "unseen",
    )

    @checked
    def __init__(
        self,
        dt: Annotated[float, positive()] = 0.25,  # s
        v_std: float = 0.05,
        w_std: float = 0.05,
        range_std: float = 0.05,
        bearing_std: float = 0.02,
        association: Annotated[str, one_of("known", "nearest")] = "known",
        max_landmarks: Annotated[int, at_least(0)] = 0,
        motion_noise_scale: Annotated[float, non_negative()] = 1.0,
        dtype: Annotated[str, one_of("float32", "float64")] = "float64",
        jacobians: Annotated[str, one_of(*JACOBIANS)] = "observability_constrained",
        reanchor_distance: Annotated[float, non_negative()] = 1.0,
        outlier_gate: Annotated[float, non_negative()] = CHI2_2DOF_9999,
        odometry_bias_std: Annotated[float, non_negative()] = 0.0,
        position_noise_std: Annotated[float, non_negative()] = 0.01,
        confirm_sightings: Annotated[int, at_least(1)] = 3,
        tentative_timeout: Annotated[float, positive()] = 2.0,
        sensor_range: Annotated[float, positive()] = 5.0,
    ):
        super().__init__()
        self.dt = float(dt)
        self.v_std, self.w_std = float(v_std) * motion_noise_scale, float(w_std) * motion_noise_scale
        self.range_var = max(float(range_std) ** 2, VARIANCE_FLOOR)
        self.bearing_var = max(float(bearing_std) ** 2, VARIANCE_FLOOR)
        self.association, self.max_landmarks = association, int(max_landmarks)
        self.jacobians = jacobians
        self.first_estimates = jacobians != "standard"  # both variants keep first estimates
        self.reanchor_distance = float(reanchor_distance)
        self.outlier_gate = float(outlier_gate)
        self.odometry_bias_std = float(odometry_bias_std)
        self.map_start = POSE + (BIAS if odometry_bias_std > 0 else 0)
        self.position_variance = float(position_noise_std) ** 2 * self.dt  # m^2 per step
        self.state_dtype = getattr(torch, dtype)
        self.confirm_sightings = int(confirm_sightings)
        self.tentative_steps = math.floor(float(tentative_timeout) / self.dt + 1e-9)  # unseen longer: forgotten
        self.tentative = association == "nearest" and self.confirm_sightings > 1
        self.sensor_range = float(sensor_range)
        self.register_buffer("mean", torch.zeros(0, 0, dtype=self.state_dtype), persistent=False)
        self.register_buffer("covariance", torch.zeros(0, 0, 0, dtype=self.state_dtype), persistent=False)
        self.register_buffer("slot_of", torch.zeros(0, 0, dtype=torch.long), persistent=False)
        self.register_buffer("slots_used", torch.zeros(0, dtype=torch.long), persistent=False)
        self.register_buffer("prior_pose", torch.zeros(0, POSE, dtype=self.state_dtype), persistent=False)
        self.register_buffer("first_map", torch.zeros(0, 0, dtype=self.state_dtype), persistent=False)
        self.register_buffer("dropped", torch.zeros(0, dtype=torch.long), persistent=False)
        self.register_buffer("sightings", torch.zeros(0, 0, dtype=torch.long), persistent=False)
        self.register_buffer("unseen", torch.zeros(0, 0, dtype=torch.long), persistent=False)

    @classmethod
    def memory_per_env(cls, cfg):
        """The joint covariance, (3 + 2 x slots)^2 floats, dominates."""
        slots = landmark_slots(cfg)
        state = 3 + 2 * slots
        width = 8 if cfg.localiser.get("dtype", "float64") == "float64" else 4
        return "EKF-SLAM", state * state * width, f"{slots} landmark slots"

    # -- state -----------------------------------------------------------------------------
    @property
    def num_slots(self) -> int:
        return (self.mean.shape[-1] - self.map_start) // 2 - 1

    def allocate(self, batch, tensordict, device):
        observed = tensordict.get("landmark_range").shape[-1]
        slots = self.max_landmarks or observed
        n = self.map_start + 2 * (slots + 1)
        self.mean = torch.zeros(batch, n, dtype=self.state_dtype, device=device)
        self.covariance = torch.zeros(batch, n, n, dtype=self.state_dtype, device=device)
        self.slot_of = torch.full((batch, observed), -1, dtype=torch.long, device=device)
        self.slots_used = torch.zeros(batch, dtype=torch.long, device=device)
        self.prior_pose = torch.zeros(batch, POSE, dtype=self.state_dtype, device=device)
        self.first_map = torch.zeros(batch, n, dtype=self.state_dtype, device=device)
        self.dropped = torch.zeros(batch, dtype=torch.long, device=device)
        tracked = slots + 1 if self.tentative else 0
        self.sightings = torch.zeros(batch, tracked, dtype=torch.long, device=device)
        self.unseen = torch.zeros(batch, tracked, dtype=torch.long, device=device)

    def initialise(self, rows, start_pose, tensordict):
        self.mean[rows] = 0.0
        self.mean[rows, :POSE] = start_pose.to(self.state_dtype)
        self.prior_pose[rows] = start_pose.to(self.state_dtype)
        self.first_map[rows] = 0.0
        self.dropped[rows] = 0
        self.covariance[rows] = 0.0
        if self.odometry_bias_std > 0:  # the bias (v, w): mean 0, its prior variance on the diagonal
            bias = torch.arange(POSE, POSE + BIAS, device=self.mean.device)
            self.covariance[rows[:, None], bias, bias] = self.odometry_bias_std**2
        self.slot_of[rows] = -1
        self.slots_used[rows] = 0
        self.sightings[rows] = 0
        self.unseen[rows] = 0

    def live_size(self) -> int:
        """State entries any env uses: the pose and the used prefix of map slots."""
        return self.map_start + 2 * (int(self.slots_used.max()) if len(self.slots_used) else 0)

    # -- one filter step ---------------------------------------------------------------------
    def update(self, tensordict: TensorDictBase) -> None:
        self.step(*(tensordict.get(k) for k in ("odometry", "landmark_range", "landmark_bearing", "landmark_visible")))

    def step(self, odometry, ranges, bearing, visible) -> None:
        """Predict, associate, correct with the known landmarks, add the new ones.

        One host read per step, of four integers (:meth:`_step_sizes`): the most map slots any env
        uses, the most landmarks any env sees now, the most slots any env will use after this step,
        and whether any env opens one. The first sizes the prediction, association and correction
        (the used prefix: a slot opened this step is still empty until its landmark is added), the
        second the padded scan, the third the landmark addition, which the fourth skips when no env
        opens a slot (on a CPU most of the cost of a step without new landmarks). With known
        association the last two are exact (a visible landmark without a slot opens one); with
        nearest association they are bounds from the first two. Everything else is masked tensor
        work, run whether or not an env has anything to do."""
        odometry = odometry.to(self.state_dtype)
        used, k, after, opens = self._step_sizes(visible) if len(visible) else (0, 0, 0, 0)
        n = self.map_start + 2 * used
        self.predict(odometry, n)
        if self.tentative and used:
            self._forget_unconfirmed(n)
        if k == 0:
            return
        z, valid, env_slot = self._padded_scan(ranges.to(self.state_dtype), bearing.to(self.state_dtype), visible, k)
        if self.first_estimates and self.reanchor_distance > 0:
            self._reanchor(n)
        target, known, new = self._associate(z, valid, env_slot, n)
        if used:  # else no env knows a landmark yet (from the value already read)
            self.correct(z, target, known, n)
        if opens:
            self.add_landmarks(z, target, new, self.map_start + 2 * after)

    def _step_sizes(self, visible) -> list[int]:
        """The one host read of :meth:`step`: slots used (max over envs), landmarks in view (max),
        slots used after this step (max; exact for known association, else an upper bound), and
        whether any env may open a slot (exact for known association, else whether any sees one)."""
        in_view = visible.sum(-1)
        opening = (visible & (self.slot_of < 0)).sum(-1) if self.association == "known" else in_view
        after = torch.clamp_max(self.slots_used + opening, self.num_slots)
        opens = (after > self.slots_used).any()
        if self.tentative:  # a hole a forgotten landmark left below the used prefix may be filled
            opens = opens | (in_view > 0).any()
        return torch.stack([self.slots_used.max(), in_view.max(), after.max(), opens.long()]).tolist()

    def predict(self, odometry: torch.Tensor, n: int) -> None:
        """Move the pose by the commanded ``odometry`` (B, 2), times (1 + the estimated bias) where
        the filter keeps one; propagate the covariance rows and columns of the pose through the
        unicycle Jacobians ``T = [G | V diag(v, w)]`` (pose, then bias) and add the odometry noise;
        ``n`` state entries at least cover what any env uses."""
        pose = self.mean[:, :POSE]
        executed = odometry
        if self.odometry_bias_std > 0:
            executed = odometry * (1 + self.mean[:, POSE : POSE + BIAS])
        G, V = unicycle_jacobians(pose, executed[:, 0], executed[:, 1], self.dt)
        noise = torch.tensor([self.v_std**2, self.w_std**2], dtype=self.state_dtype, device=pose.device)
        predicted = unicycle_step(pose, executed[:, 0], executed[:, 1], self.dt)
        if self.first_estimates:  # d position / d heading from the last predicted pose, not the corrected one
            moved = predicted[:, :2] - self.prior_pose[:, :2]
            G = G.clone()
            G[:, 0, 2], G[:, 1, 2] = -moved[:, 1], moved[:, 0]
            self.prior_pose = predicted.clone()
        self.mean[:, :POSE] = predicted
        covariance = self.covariance
        if self.odometry_bias_std == 0:
            pose_block = covariance[:, :POSE, :POSE]
            covariance[:, :POSE, :POSE] = G @ pose_block @ G.transpose(-1, -2) + (V * noise) @ V.transpose(-1, -2)
            if n > POSE:
                cross = G @ covariance[:, :POSE, POSE:n]
                covariance[:, :POSE, POSE:n] = cross
                covariance[:, POSE:n, :POSE] = cross.transpose(-1, -2)
        else:
            T = torch.cat([G, V * odometry[:, None, :]], -1)  # (B, 3, 5): d pose' / d (pose, bias)
            covariance[:, :POSE, :n] = T @ covariance[:, : POSE + BIAS, :n]
            covariance[:, :n, :POSE] = covariance[:, :n, : POSE + BIAS] @ T.transpose(-1, -2)
            covariance[:, :POSE, :POSE] += (V * noise) @ V.transpose(-1, -2)
        if self.position_variance > 0:  # motion the unicycle model does not explain, isotropic in x, y
            covariance[:, 0, 0] += self.position_variance
            covariance[:, 1, 1] += self.position_variance

    @staticmethod
    def _padded_scan(ranges, bearing, visible, k: int):
        """This scan as (B, K) arrays, ``k`` the most landmarks any env sees, in env-slot order:
        measurements z (B, K, 2), validity (B, K) and env landmark slot (B, K). Each visible reading
        is scattered to its rank among its env's visible ones; the hidden ones to a column K that is
        then dropped (no ``nonzero``, so no host read)."""
        batch, slots = visible.shape
        place = torch.where(visible, torch.cumsum(visible.long(), -1) - 1, k)  # (B, L)
        z = torch.zeros(batch, k + 1, 2, dtype=ranges.dtype, device=ranges.device)
        z.scatter_(1, place[..., None].expand(batch, slots, 2), torch.stack([ranges, bearing], -1))
        valid = torch.zeros(batch, k + 1, dtype=torch.bool, device=visible.device).scatter_(1, place, visible)
        env_slot = torch.zeros(batch, k + 1, dtype=torch.long, device=visible.device)
        env_slot.scatter_(1, place, torch.arange(slots, device=visible.device).expand(batch, slots))
        return z[:, :k], valid[:, :k], env_slot[:, :k]

    def _reanchor(self, n: int) -> None:
        """Move the first estimate of every landmark whose estimate has since moved more than
        ``reanchor_distance`` m to where it is now: a linearisation point that far off breaks the
        Jacobian more than the spurious information its update costs."""
        batch = len(self.mean)
        m = self.map_start
        current, first = self.mean[:, m:n].view(batch, -1, 2), self.first_map[:, m:n].view(batch, -1, 2)
        far = (current - first).norm(dim=-1, keepdim=True) > self.reanchor_distance
        self.first_map[:, m:n] = torch.where(far, current, first).view(batch, -1)

    def _linearised_observation(self, pose, landmark, first):
        """Predicted measurement of ``landmark`` (B, U, 2) from ``pose`` (B, 1, 3) and its Jacobians,
        taken at the landmark's ``first`` estimate (B, U, 2) under FEJ, at ``landmark`` otherwise."""
        z_hat, H_pose, H_landmark = observation_model(pose, landmark)
        if self.jacobians == "first_estimates":
            _, H_pose, H_landmark = observation_model(pose, first)
        elif self.jacobians == "observability_constrained":
            H_pose, H_landmark = observability_constrained(H_pose, H_landmark, pose.expand(*first.shape[:-1], 3), first)
        return z_hat, H_pose, H_landmark

    def correct(self, z, target, known, n: int) -> None:
        """Joint Joseph-form correction with every observation of a known landmark (a no-op for an
        env with none: its rows of the stacked Jacobian are zero)."""
        batch, k = known.shape
        slots = torch.where(known, target, 0)
        columns = landmark_columns(slots, self.map_start)  # (B, K, 2)
        pose = self.mean[:, None, :POSE]
        landmark = self.mean.gather(1, columns.view(batch, 2 * k)).view(batch, k, 2)
        first = self.first_map.gather(1, columns.view(batch, 2 * k)).view(batch, k, 2)
        z_hat, H_pose, H_landmark = self._linearised_observation(pose, landmark, first)
        innovation = torch.stack([z[..., 0] - z_hat[..., 0], wrap_angle(z[..., 1] - z_hat[..., 1])], -1)
        mask = known[..., None, None].to(self.state_dtype)
        H_pose, H_landmark = H_pose * mask, H_landmark * mask
        variances = torch.tensor([self.range_var, self.bearing_var], dtype=self.state_dtype, device=z.device)
        noise = torch.where(known[..., None], variances, 1.0).view(batch, 2 * k)
        cross, S = joint_innovation(self.covariance[:, :n, :n], H_pose, H_landmark, columns, noise)
        if self.association == "known" and self.outlier_gate > 0:
            # an identified reading far outside its own innovation covariance (the 2x2 diagonal
            # block of the joint S) is a false return: its rows leave the update, as if unobserved
            own = torch.diagonal(S.view(batch, k, 2, k, 2), dim1=1, dim2=3).permute(0, 3, 1, 2)  # (B, K, 2, 2)
            distance = mahalanobis_squared(
                (innovation[..., 0], innovation[..., 1]), (own[..., 0, 0], own[..., 0, 1], own[..., 1, 1])
            )
            rejected = known & (distance > self.outlier_gate)
            self.dropped += rejected.sum(-1)
            known = known & ~rejected
            keep = known[..., None].expand(batch, k, 2).reshape(batch, 2 * k).to(S.dtype)
            cross = cross * keep[:, None, :]
            S = S * keep[:, :, None] * keep[:, None, :] + torch.diag_embed(1 - keep)
        innovation = torch.where(known[..., None], innovation, 0.0).view(batch, 2 * k)
        covariance = self.covariance[:, :n, :n]
        mean, _ = joseph_update(self.mean[:, :n], covariance, innovation, cross, S, out=covariance)
        mean[:, 2] = wrap_angle(mean[:, 2])
        self.mean[:, :n] = mean

    def add_landmarks(self, z, target, new, n: int) -> None:
        """Append the landmarks first seen now at their map slots ``target`` (B, K): mean from the
        inverse observation model at the corrected pose, covariance and cross-covariances
        ``G_pose Sigma G_pose^T + G_z R G_z^T`` and ``G_pose Sigma_pose,:``.

        On the CPU only the envs that open a slot are computed (a few of a batch at a step; their
        state is gathered and written back): every other env's writes go to the spare slot, which
        the end zeroes for all envs, so the state is the same to the bit (tests/test_ekf_slam.py).
        A GPU step takes the whole batch: the row index would be a host read."""
        n_old = n  # already counts the new slots; their rows and columns are still zero
        # writes that must go nowhere go to the first slot no env uses (the spare slot M when all are used)
        spare = (n_old - self.map_start) // 2
        width = n_old + 2  # the used state and the spare slot
        if host_reads_are_free(new):
            rows = new.any(-1).nonzero().squeeze(-1)
            z, target, new = z[rows], target[rows], new[rows]
            mean, first_map, live = self.mean[rows], self.first_map[rows], self.covariance[rows, :width, :width]
        else:
            rows, mean, first_map, live = None, self.mean, self.first_map, self.covariance[:, :width, :width]
        batch, k = new.shape
        position, G_pose, G_z = inverse_observation(mean[:, None, :POSE], z[..., 0], z[..., 1])
        mask = new[..., None, None].to(self.state_dtype)
        G_pose = G_pose * mask
        rows_of = landmark_columns(torch.where(new, target, spare), self.map_start).view(batch, 2 * k)
        R = torch.diag(torch.tensor([self.range_var, self.bearing_var], dtype=self.state_dtype, device=z.device))
        G_flat = G_pose.reshape(batch, 2 * k, POSE)
        cross = torch.bmm(G_flat, live[:, :POSE, :n_old])  # (B, 2K, n): G_pose Sigma_pose,:
        own = (G_z @ R @ G_z.transpose(-1, -2)) * mask  # (B, K, 2, 2)
        eye = torch.eye(k, dtype=self.state_dtype, device=z.device)
        block = torch.bmm(cross[:, :, :POSE], G_flat.transpose(1, 2))  # G_pose Sigma_pose G_pose^T
        block = block + (eye[None, :, None, :, None] * own[:, :, :, None, :]).reshape(batch, 2 * k, 2 * k)
        # each new landmark's row: cross-covariances with the state so far, then its block with this
        # step's other new landmarks; written as rows, then as columns (symmetric)
        landmark_rows = torch.zeros(batch, 2 * k, width, dtype=self.state_dtype, device=z.device)
        landmark_rows[:, :, :n_old] = cross
        landmark_rows.scatter_(2, rows_of[:, None, :].expand(batch, 2 * k, 2 * k), block)
        live.scatter_(1, rows_of[..., None].expand(batch, 2 * k, width), landmark_rows)
        live.scatter_(2, rows_of[:, None, :].expand(batch, width, 2 * k), landmark_rows.transpose(1, 2))
        placed = torch.where(new[..., None], position, 0.0).view(batch, 2 * k)
        mean.scatter_(1, rows_of, placed)
        first_map.scatter_(1, rows_of, placed)
        if rows is not None:
            self.mean[rows], self.first_map[rows] = mean, first_map
            self.covariance[rows, :width, :width] = live
        self.mean[:, n_old:width] = 0.0
        self.first_map[:, n_old:width] = 0.0
        self.covariance[:, n_old:width, :width] = 0.0
        self.covariance[:, :width, n_old:width] = 0.0

    # -- outputs -------------------------------------------------------------------------------
    def outputs(self, tensordict):
        return {
            self.out_key: self.mean[:, :POSE].float(),
            self.covariance_key: self.covariance[:, :POSE, :POSE].float(),
        }

    def estimated_landmarks(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Each env's map: means (B, M, 2) in map-slot order and the mask of used slots (B, M)."""
        slots = self.num_slots
        means = self.mean[:, self.map_start : self.map_start + 2 * slots].reshape(-1, slots, 2).float()
        if self.tentative:  # the confirmed landmarks: a tentative one is not yet part of the map
            return means, self.sightings[:, :slots] >= self.confirm_sightings
        used = torch.arange(slots, device=means.device)[None, :] < self.slots_used[:, None]
        return means, used

    def estimated_landmark_spread(self) -> torch.Tensor:
        """Each map slot's largest position standard deviation (B, M) in m, from its 2 x 2 block of
        the joint covariance (0 for an unused slot)."""
        start, stop = self.map_start, self.map_start + 2 * self.num_slots
        diagonal = self.covariance.diagonal(dim1=1, dim2=2)[:, start:stop]
        beside = self.covariance.diagonal(offset=1, dim1=1, dim2=2)[:, start:stop:2]  # each block's xy
        return largest_std(diagonal[:, 0::2], beside, diagonal[:, 1::2]).float()
