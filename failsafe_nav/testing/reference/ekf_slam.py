"""A per-env dense EKF-SLAM in loops and NumPy, one landmark at a time."""

from __future__ import annotations

import math

import numpy as np

from failsafe_nav.testing.reference.common import GATE, NEW_GATE, _control_jacobian, _move, _predict, _wrap


def _pose_jacobian(pose, v, w, dt, step=1e-6):
    """d pose' / d pose of one unicycle step by central differences."""
    columns = []
    for i in range(3):
        delta = np.zeros(3)
        delta[i] = step
        diff = _move(pose + delta, v, w, dt) - _move(pose - delta, v, w, dt)
        diff[2] = _wrap(diff[2])
        columns.append(diff / (2 * step))
    return np.stack(columns, 1)


class ReferenceEKFSLAM:
    """EKF-SLAM for one env with dense matrices: predict, associate, one stacked correction in
    Joseph form, then new landmarks appended one at a time. Map slots are allocated on first
    sight (known association: in env-slot order of the scan). ``jacobians="first_estimates"``:
    FEJ-EKF (Huang, Mourikis and Roumeliotis 2008), the motion Jacobian's heading column from the
    last predicted pose, every observation Jacobian at the landmark's first estimate;
    ``"observability_constrained"``: OC-EKF (Huang et al. 2010), the same motion Jacobian and each
    observation Jacobian with its part along the unobservable directions removed. Nearest
    association: one to one under GATE by ascending distance, a new landmark only beyond
    NEW_GATE from every mapped one; a landmark seen fewer than ``confirm_sightings`` times is
    tentative and, unseen for ``tentative_timeout`` s while its estimate is within ``sensor_range``
    of the pose's, zeroed out of the state, its slot (a hole)
    taken by the next new landmark. ``odometry_bias_std`` > 0: the relative (v, w) bias in the
    state after the pose; ``position_noise_std``: isotropic position noise (m/sqrt(s))."""

    def __init__(
        self,
        start_pose,
        dt,
        v_std,
        w_std,
        range_std,
        bearing_std,
        association="known",
        max_landmarks=64,
        jacobians="standard",
        outlier_gate=0.0,
        odometry_bias_std=0.0,
        position_noise_std=0.0,
        confirm_sightings=3,
        tentative_timeout=2.0,
        sensor_range=5.0,
    ):
        self.bias = odometry_bias_std > 0
        self.tentative = association == "nearest" and confirm_sightings > 1
        self.confirm_sightings = confirm_sightings
        self.tentative_steps = math.floor(tentative_timeout / dt + 1e-9)
        self.sensor_range = sensor_range
        self.sightings: dict[int, list[int]] = {}  # slot -> [sightings, steps unseen] (tentative only)
        self.map_start = 5 if self.bias else 3
        self.position_variance = position_noise_std**2 * dt
        self.mean = np.concatenate([np.array(start_pose, dtype=np.float64), np.zeros(self.map_start - 3)])
        self.outlier_gate = outlier_gate
        self.jacobians = jacobians
        self.prior_pose = self.mean.copy()
        self.first: list[np.ndarray] = []  # each map slot's landmark as first estimated
        self.dropped = 0  # ambiguous observations (nearest association)
        self.cov = np.diag([0.0, 0.0, 0.0] + [odometry_bias_std**2] * (self.map_start - 3))
        self.dt, self.M = dt, np.diag([v_std**2, w_std**2])
        self.R = np.diag([range_std**2, bearing_std**2])
        self.association, self.max_landmarks = association, max_landmarks
        self.slot_of: dict[int, int] = {}

    @property
    def landmarks(self) -> int:
        return (len(self.mean) - self.map_start) // 2

    def step(self, odometry, ranges, bearings, visible):
        v_command, w_command = odometry
        v, w = v_command, w_command
        if self.bias:
            v, w = v_command * (1 + self.mean[3]), w_command * (1 + self.mean[4])
        G = np.eye(len(self.mean))
        G[:3, :3] = _pose_jacobian(self.mean[:3], v, w, self.dt)
        V = np.zeros((len(self.mean), 2))
        V[:3] = _control_jacobian(self.mean[:3], v, w, self.dt)
        if self.bias:
            G[:3, 3:5] = V[:3] * np.array([v_command, w_command])
        self.mean[:3] = _move(self.mean[:3], v, w, self.dt)
        if self.jacobians != "standard":
            G[0, 2] = -(self.mean[1] - self.prior_pose[1])
            G[1, 2] = self.mean[0] - self.prior_pose[0]
            self.prior_pose = self.mean[:3].copy()
        self.cov = G @ self.cov @ G.T + V @ self.M @ V.T
        self.cov[0, 0] += self.position_variance
        self.cov[1, 1] += self.position_variance
        if self.tentative:
            self._forget_unconfirmed()
        observations = [(j, ranges[j], bearings[j]) for j in range(len(visible)) if visible[j]]
        known, new = self._associate(observations)
        self._correct(known)
        for z_r, z_b, slot in new:
            self._add(z_r, z_b, slot)

    def _observation(self, slot):
        """Predicted (range, bearing) of map ``slot`` and the dense Jacobian (2, n)."""
        first = self.map_start + 2 * slot
        mean = self.mean[first : first + 2]
        z_hat, H_landmark = _predict(self.mean[:3], mean)
        if self.jacobians == "first_estimates":
            _, H_landmark = _predict(self.mean[:3], self.first[slot])
        H = np.zeros((2, len(self.mean)))
        H[:, :2] = -H_landmark
        H[1, 2] = -1.0
        H[:, first : first + 2] = H_landmark
        if self.jacobians == "observability_constrained":
            columns = [0, 1, 2, first, first + 1]
            (x, y), (lx, ly) = self.mean[:2], self.first[slot]
            N = np.array([[1, 0, -y], [0, 1, x], [0, 0, 1], [1, 0, -ly], [0, 1, lx]], dtype=np.float64)
            block = H[:, columns]
            H[:, columns] = block - block @ N @ np.linalg.inv(N.T @ N) @ N.T
        return z_hat, H

    def _associate(self, observations):
        known, new = [], []
        used = self.landmarks
        for env_slot, z_r, z_b in observations:
            if self.association == "known":
                if env_slot in self.slot_of:
                    slot = self.slot_of[env_slot]
                    if self.outlier_gate > 0 and self._distance(slot, z_r, z_b) > self.outlier_gate:
                        self.dropped += 1
                    else:
                        known.append((slot, z_r, z_b))
                elif used < self.max_landmarks:
                    self.slot_of[env_slot] = used
                    new.append((z_r, z_b, used))
                    used += 1
        if self.association == "known":
            return known, new
        distance = np.full((len(observations), max(self.landmarks, 1)), math.inf)
        for i, (_, z_r, z_b) in enumerate(observations):
            for slot in range(self.landmarks):
                if not self.tentative or slot in self.sightings:  # a forgotten landmark leaves a hole
                    distance[i, slot] = self._distance(slot, z_r, z_b)
        nearest = distance.min(1) if len(observations) else distance
        free, taken = distance.copy(), {}
        while free.size and free.min() < GATE:
            i, slot = np.unravel_index(int(free.argmin()), free.shape)
            taken[int(i)] = int(slot)
            free[i, :], free[:, slot] = math.inf, math.inf
        holes = [slot for slot in range(self.landmarks) if self.tentative and slot not in self.sightings]
        occupied = self.landmarks - len(holes)
        for i, (_, z_r, z_b) in enumerate(observations):
            if i in taken:
                known.append((taken[i], z_r, z_b))
                if self.tentative:
                    count = self.sightings[taken[i]]
                    count[0], count[1] = min(count[0] + 1, self.confirm_sightings), 0
            elif nearest[i] <= NEW_GATE:
                self.dropped += 1
            elif occupied < self.max_landmarks:
                slot = holes.pop(0) if holes else used
                used = max(used, slot + 1)
                occupied += 1
                if self.tentative:
                    self.sightings[slot] = [1, 0]
                new.append((z_r, z_b, slot))
        return known, new

    def _forget_unconfirmed(self):
        """Every tentative landmark unseen in range for longer than the timeout: zeroed out of the state."""
        for slot in list(self.sightings):
            count = self.sightings[slot]
            estimate = self.mean[self.map_start + 2 * slot : self.map_start + 2 * slot + 2]
            count[1] += int(np.linalg.norm(estimate - self.mean[:2]) < self.sensor_range)
            if count[0] < self.confirm_sightings and count[1] > self.tentative_steps:
                rows = [self.map_start + 2 * slot, self.map_start + 2 * slot + 1]
                self.mean[rows] = 0.0
                self.cov[rows, :], self.cov[:, rows] = 0.0, 0.0
                self.first[slot] = np.zeros(2)
                del self.sightings[slot]

    def _distance(self, slot, z_r, z_b):
        """Squared Mahalanobis distance of (z_r, z_b) to map ``slot``."""
        z_hat, H = self._observation(slot)
        S = H @ self.cov @ H.T + self.R
        nu = np.array([z_r - z_hat[0], _wrap(z_b - z_hat[1])])
        return float(nu @ np.linalg.solve(S, nu))

    def _correct(self, known):
        if not known:
            return
        rows, residuals = [], []
        for slot, z_r, z_b in known:
            z_hat, H = self._observation(slot)
            rows.append(H)
            residuals.append([z_r - z_hat[0], _wrap(z_b - z_hat[1])])
        H, nu = np.vstack(rows), np.concatenate(residuals)
        R = np.kron(np.eye(len(known)), self.R)
        S = H @ self.cov @ H.T + R
        K = self.cov @ H.T @ np.linalg.inv(S)
        self.mean = self.mean + K @ nu
        self.mean[2] = _wrap(self.mean[2])
        I_KH = np.eye(len(self.mean)) - K @ H
        self.cov = I_KH @ self.cov @ I_KH.T + K @ R @ K.T

    def _add(self, z_r, z_b, slot):
        x, y, th = self.mean[:3]
        angle = th + z_b
        c, s = math.cos(angle), math.sin(angle)
        r = max(z_r, 1e-3)
        G_pose = np.array([[1.0, 0.0, -z_r * s], [0.0, 1.0, z_r * c]])
        G_z = np.array([[c, -r * s], [s, r * c]])
        cross = G_pose @ self.cov[:3, :]
        block = G_pose @ self.cov[:3, :3] @ G_pose.T + G_z @ self.R @ G_z.T
        if slot < self.landmarks:  # a hole a forgotten landmark left: its rows and columns are zero
            rows = [self.map_start + 2 * slot, self.map_start + 2 * slot + 1]
            self.cov[rows, :], self.cov[:, rows] = cross, cross.T
            self.cov[np.ix_(rows, rows)] = block
            self.mean[rows] = [x + z_r * c, y + z_r * s]
            self.first[slot] = self.mean[rows].copy()
            return
        n = len(self.mean)
        cov = np.zeros((n + 2, n + 2))
        cov[:n, :n] = self.cov
        cov[n:, :n] = cross
        cov[:n, n:] = cross.T
        cov[n:, n:] = block
        self.cov = cov
        self.mean = np.concatenate([self.mean, [x + z_r * c, y + z_r * s]])
        self.first.append(self.mean[-2:].copy())
