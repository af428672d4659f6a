"""A per-particle FastSLAM (1.0 and 2.0) in loops and NumPy, one landmark at a time."""

from __future__ import annotations

import copy
import math

import numpy as np

from failsafe_nav.testing.reference.common import GATE, NEW_GATE, _control_jacobian, _move, _predict, _wrap


class ReferenceParticle:
    def __init__(self, pose):
        self.pose = np.array(pose, dtype=np.float64)
        self.log_weight = 0.0
        self.landmarks: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.sightings: dict[int, list[int]] = {}  # slot -> [sightings, steps unseen in range] (tentative)


def _gaussian_log_pdf(residual, covariance):
    _, log_det = np.linalg.slogdet(covariance)
    return float(
        -0.5 * residual @ np.linalg.solve(covariance, residual)
        - 0.5 * log_det
        - 0.5 * len(residual) * math.log(2 * math.pi)
    )


class ReferenceFastSLAM:
    """FastSLAM 1.0 or 2.0 (``proposal``) for one env, particle by particle. Nearest association:
    a gate pair, and a new landmark tentative until its ``confirm_sightings``-th sighting, forgotten
    when unseen for ``tentative_timeout`` s within ``sensor_range`` of the particle's pose."""

    def __init__(
        self,
        start_pose,
        num_particles,
        dt,
        v_std,
        w_std,
        range_std,
        bearing_std,
        resample_threshold=0.5,
        resampling="systematic",
        association="known",
        max_landmarks=64,
        proposal="fastslam1",
        confirm_sightings=3,
        tentative_timeout=2.0,
        sensor_range=5.0,
    ):
        self.particles = [ReferenceParticle(start_pose) for _ in range(num_particles)]
        for p in self.particles:
            p.log_weight = -math.log(num_particles)
        self.dt, self.v_std, self.w_std = dt, v_std, w_std
        self.R = np.diag([range_std**2, bearing_std**2])
        self.threshold, self.resampling, self.association = resample_threshold, resampling, association
        self.max_landmarks = max_landmarks
        self.proposal = proposal
        self.tentative = association == "nearest" and confirm_sightings > 1
        self.confirm_sightings = confirm_sightings
        self.tentative_steps = math.floor(tentative_timeout / dt + 1e-9)
        self.sensor_range = sensor_range

    def step(self, odometry, ranges, bearings, visible, noise, uniforms):
        """``noise`` (P, 2) standard normals for the motion, ``uniforms`` (P,) for resampling."""
        observations = [(j, ranges[j], bearings[j]) for j in range(len(visible)) if visible[j]]
        if self.tentative and len(visible):
            for p in self.particles:
                self._forget_unconfirmed(p)
        for i, p in enumerate(self.particles):
            if self.proposal == "fastslam2":
                targets = self._fastslam2_move(p, odometry, observations, noise[i])
            else:
                v = odometry[0] + self.v_std * noise[i][0]
                w = odometry[1] + self.w_std * noise[i][1]
                p.pose = _move(p.pose, v, w, self.dt)
                targets = self._associate(p, p.pose, observations)
            for (_slot, z_r, z_b), (target, is_new) in zip(observations, targets):
                if target is None:
                    continue
                if self.tentative:
                    count = p.sightings.setdefault(target, [0, 0])
                    count[0], count[1] = min(count[0] + 1, self.confirm_sightings), 0
                if is_new:
                    self._initialise(p, target, z_r, z_b)
                    if self.association == "nearest":
                        p.log_weight += (
                            -0.5 * GATE - 0.5 * math.log(self.R[0, 0] * self.R[1, 1]) - math.log(2 * math.pi)
                        )
                else:
                    loglik = self._ekf(p, target, z_r, z_b)
                    if self.proposal == "fastslam1":
                        p.log_weight += loglik
        self._normalise()
        if self.effective_sample_size() < self.threshold * len(self.particles):
            self._resample(uniforms)

    def _fastslam2_move(self, particle, odometry, observations, noise):
        """Sample the pose from N(mu, C) over the control noise, C = (M^-1 + A^T Q^-1 A)^-1, with
        every observation of a known landmark stacked (dense matrices), and add the log of their
        joint marginal N(z; z_hat, A M A^T + Q) to the weight. Returns the association."""
        v, w = odometry
        predicted = _move(particle.pose, v, w, self.dt)
        targets = self._associate(particle, predicted, observations)
        V = _control_jacobian(particle.pose, v, w, self.dt)
        rows, residuals, blocks = [], [], []
        for (_, z_r, z_b), (target, is_new) in zip(observations, targets):
            if target is None or is_new:
                continue
            mean, cov = particle.landmarks[target]
            z_hat, H_landmark = _predict(predicted, mean)
            H_pose = np.hstack([-H_landmark, np.array([[0.0], [-1.0]])])
            rows.append(H_pose @ V)
            residuals.append([z_r - z_hat[0], _wrap(z_b - z_hat[1])])
            blocks.append(H_landmark @ cov @ H_landmark.T + self.R)
        M = np.diag([self.v_std**2, self.w_std**2])
        if rows:
            A, r = np.vstack(rows), np.concatenate(residuals)
            Q = np.zeros((len(r), len(r)))
            for k, block in enumerate(blocks):
                Q[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = block
            C = np.linalg.inv(np.linalg.inv(M) + A.T @ np.linalg.solve(Q, A))
            mu = C @ A.T @ np.linalg.solve(Q, r)
            particle.log_weight += _gaussian_log_pdf(r, A @ M @ A.T + Q)
        else:
            C, mu = M, np.zeros(2)
        draw = mu + np.linalg.cholesky(C) @ np.asarray(noise, dtype=np.float64)
        particle.pose = _move(particle.pose, v + draw[0], w + draw[1], self.dt)
        return targets

    def _associate(self, particle, pose, observations):
        if self.association == "known":
            return [(slot, slot not in particle.landmarks) for slot, _, _ in observations]
        known = dict(particle.landmarks)
        free = len(known)
        holes = [slot for slot in range(self.max_landmarks) if slot not in known]  # tentative: holes first
        out = []
        for _, z_r, z_b in observations:
            best, best_slot = math.inf, None
            for slot, (mean, cov) in known.items():
                z_hat, H = _predict(pose, mean)
                S = H @ cov @ H.T + self.R
                nu = np.array([z_r - z_hat[0], _wrap(z_b - z_hat[1])])
                d = float(nu @ np.linalg.solve(S, nu))
                if d < best:
                    best, best_slot = d, slot
            if best < GATE:
                out.append((best_slot, False))
            elif best <= NEW_GATE:  # ambiguous: neither a re-observation nor a new landmark
                out.append((None, False))
            elif self.tentative:
                out.append((holes.pop(0), True) if holes else (None, True))
            else:
                out.append((free, True) if free < self.max_landmarks else (None, True))
                free += 1
        return out

    def _forget_unconfirmed(self, particle):
        for slot in list(particle.sightings):
            count = particle.sightings[slot]
            mean, _ = particle.landmarks[slot]
            count[1] += int(np.linalg.norm(mean - particle.pose[:2]) < self.sensor_range)
            if count[0] < self.confirm_sightings and count[1] > self.tentative_steps:
                del particle.landmarks[slot], particle.sightings[slot]

    def _initialise(self, particle, slot, z_r, z_b):
        x, y, th = particle.pose
        angle = th + z_b
        c, s = math.cos(angle), math.sin(angle)
        r = max(z_r, 1e-3)
        H_inv = np.array([[c, -r * s], [s, r * c]])
        cov = H_inv @ self.R @ H_inv.T + 1e-6 * np.eye(2)
        particle.landmarks[slot] = (np.array([x + z_r * c, y + z_r * s]), cov)

    def _ekf(self, particle, slot, z_r, z_b):
        mean, cov = particle.landmarks[slot]
        z_hat, H = _predict(particle.pose, mean)
        S = H @ cov @ H.T + self.R
        K = cov @ H.T @ np.linalg.inv(S)
        nu = np.array([z_r - z_hat[0], _wrap(z_b - z_hat[1])])
        new_cov = (np.eye(2) - K @ H) @ cov
        particle.landmarks[slot] = (mean + K @ nu, 0.5 * (new_cov + new_cov.T))
        return float(-0.5 * nu @ np.linalg.solve(S, nu) - 0.5 * math.log(np.linalg.det(S)) - math.log(2 * math.pi))

    def _normalise(self):
        logs = np.array([p.log_weight for p in self.particles])
        top = logs.max()
        if not np.isfinite(top):
            logs = np.full_like(logs, -math.log(len(logs)))
        else:
            logs = logs - (top + math.log(np.exp(logs - top).sum()))
        for p, lw in zip(self.particles, logs):
            p.log_weight = float(lw)

    def weights(self):
        return np.exp([p.log_weight for p in self.particles])

    def effective_sample_size(self):
        return 1.0 / float((self.weights() ** 2).sum())

    def _resample(self, uniforms):
        n = len(self.particles)
        if self.resampling == "systematic":
            positions = [(uniforms[0] + i) / n for i in range(n)]
        elif self.resampling == "stratified":
            positions = [(uniforms[i] + i) / n for i in range(n)]
        else:
            positions = list(uniforms)
        cdf = np.cumsum(self.weights())
        cdf = cdf / cdf[-1]
        chosen = [min(int(np.searchsorted(cdf, u, side="right")), n - 1) for u in positions]
        self.particles = [copy.deepcopy(self.particles[i]) for i in chosen]
        for p in self.particles:
            p.log_weight = -math.log(n)

    def estimate(self):
        w = self.weights()
        poses = np.array([p.pose for p in self.particles])
        xy = (w[:, None] * poses[:, :2]).sum(0)
        heading = math.atan2(float((w * np.sin(poses[:, 2])).sum()), float((w * np.cos(poses[:, 2])).sum()))
        return np.array([xy[0], xy[1], heading])

    def covariance(self):
        """Weighted covariance of (x, y, heading) about :meth:`estimate`, heading residuals wrapped."""
        w = self.weights()
        mean = self.estimate()
        residuals = np.array(
            [[p.pose[0] - mean[0], p.pose[1] - mean[1], _wrap(p.pose[2] - mean[2])] for p in self.particles]
        )
        return (w[:, None, None] * residuals[:, :, None] * residuals[:, None, :]).sum(0)
