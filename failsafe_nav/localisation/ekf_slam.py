"""EKF-SLAM localiser: one Gaussian over (pose, landmark map) per env, batched over envs.

Per env the state is (x, y, heading, m_1x, m_1y, ..., m_Mx, m_My) with its full covariance. A
step predicts with the unicycle model, associates this scan with the known landmarks, corrects
with all of their observations at once (one joint update linearised at the prediction, in
Joseph form), then adds the landmarks seen for the first time with their cross-covariances
(Thrun, Burgard and Fox, *Probabilistic Robotics*, ch. 10; Sola, *Simultaneous localization and
mapping with the extended Kalman filter*, 2014). Map slots are allocated on first sight so the
used slots form a prefix; the heavy algebra runs on the prefix any env of the batch uses.

``jacobians="first_estimates"`` is the first-estimates Jacobian EKF (FEJ-EKF) of Huang, Mourikis
and Roumeliotis (*Analysis and improvement of the consistency of extended Kalman filter based
SLAM*, ICRA 2008; IJRR 29(5), 2010): the standard EKF linearises the motion at the corrected
pose and each observation at the landmark's current estimate, which gives the linearised system
an observable direction (global heading) that the true system lacks, so the filter gains spurious
information about its heading and grows overconfident on long runs. FEJ evaluates the motion
Jacobian between the predicted poses of consecutive steps and every observation Jacobian at the
landmark's first estimate, restoring the true system's unobservable subspace; the innovations
still use the current estimates. FEJ diverges where a first estimate was poor (large odometry
noise): the Jacobian then points from the robot to where the landmark was first thought to be.
``jacobians="observability_constrained"`` is the OC-EKF of the same authors (*Observability-based
rules for designing consistent EKF SLAM estimators*, IJRR 29(5), 2010): the same motion Jacobian,
and each observation Jacobian the one closest (Frobenius) to the standard one that annihilates
the unobservable subspace ``N`` (two translations and the rotation about the origin, with the
predicted pose and the landmark's first estimate): ``H* = H (I - N (N^T N)^-1 N^T)`` on the
pose and landmark columns.
"""

from __future__ import annotations

import math
from typing import Annotated

import torch
from tensordict import TensorDictBase

from failsafe_nav.arguments import at_least, checked, non_negative, one_of, positive
from failsafe_nav.localisation import fastslam as fs
from failsafe_nav.localisation.base import CHI2_2DOF_99, CHI2_2DOF_9999, Localiser, landmark_slots
from failsafe_nav.sim.kinematics import unicycle_jacobians, unicycle_step, wrap_angle

POSE = 3  # state entries of the pose
BIAS = 2  # state entries of the relative odometry bias (v, w), where the filter estimates it
VARIANCE_FLOOR = 1e-10  # m^2, rad^2: a noise-free sensor model would make the innovation covariance singular
JACOBIANS = ("standard", "first_estimates", "observability_constrained")


def landmark_columns(slots: torch.Tensor, map_start: int = POSE) -> torch.Tensor:
    """State indices (..., 2) of the x and y of map ``slots`` (...), the map starting at ``map_start``."""
    first = map_start + 2 * slots
    return torch.stack([first, first + 1], -1)


def observation_model(pose: torch.Tensor, landmark: torch.Tensor):
    """Predicted (range m, bearing rad) (..., 2) of ``landmark`` (..., 2) from ``pose`` (..., 3) and
    the Jacobians w.r.t. the pose (..., 2, 3) and the landmark (..., 2, 2)."""
    r_hat, b_hat, H = fs.predict_measurement(pose, landmark)
    h11, h12, h21, h22 = H
    H_landmark = torch.stack([torch.stack([h11, h12], -1), torch.stack([h21, h22], -1)], -2)
    return torch.stack([r_hat, b_hat], -1), fs.pose_jacobian(H), H_landmark


def unobservable_directions(pose: torch.Tensor, landmark: torch.Tensor) -> torch.Tensor:
    """The directions (..., 5, 3) of (x, y, heading, landmark x, landmark y) along which no
    range-bearing measurement changes: a translation in x, in y, and a rotation about the origin,
    for a robot at ``pose`` (..., 3) and a landmark at ``landmark`` (..., 2)."""
    one, zero = torch.ones_like(pose[..., 0]), torch.zeros_like(pose[..., 0])
    rows = [
        [one, zero, -pose[..., 1]],
        [zero, one, pose[..., 0]],
        [zero, zero, one],
        [one, zero, -landmark[..., 1]],
        [zero, one, landmark[..., 0]],
    ]
    return torch.stack([torch.stack(row, -1) for row in rows], -2)


def observability_constrained(H_pose, H_landmark, pose, first):
    """OC-EKF observation Jacobians: ``[H_pose H_landmark]`` (..., 2, 3), (..., 2, 2) projected onto
    the complement of :func:`unobservable_directions` at ``pose`` (..., 3) and the landmark's
    ``first`` estimate (..., 2), the closest Jacobians that see nothing along them."""
    # Written out, as a rank-one update: H's pose columns are minus its landmark ones, so it sees
    # nothing along the two translations and ``H N = [0, 0, c]`` with c = H n_rot; the third row of
    # (N^T N)^-1 N^T is m = [(ly - y)/2, (x - lx)/2, 1, (y - ly)/2, (lx - x)/2] / (1 + |p - l|^2 / 2),
    # so H* = H - c m^T. A batched 3x3 solve per pair cost a quarter of the chain's step.
    x, y, lx, ly = pose[..., 0], pose[..., 1], first[..., 0], first[..., 1]
    c = (  # (..., 2): what H sees along the rotation about the origin
        -y[..., None] * H_pose[..., 0]
        + x[..., None] * H_pose[..., 1]
        + H_pose[..., 2]
        - ly[..., None] * H_landmark[..., 0]
        + lx[..., None] * H_landmark[..., 1]
    )
    dx, dy = x - lx, y - ly
    scale = 1.0 / (1.0 + 0.5 * (dx * dx + dy * dy))
    m_pose = torch.stack([-0.5 * dy * scale, 0.5 * dx * scale, scale], -1)  # (..., 3)
    m_landmark = torch.stack([0.5 * dy * scale, -0.5 * dx * scale], -1)  # (..., 2)
    return H_pose - c[..., :, None] * m_pose[..., None, :], H_landmark - c[..., :, None] * m_landmark[..., None, :]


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


def times_h_transpose(matrix: torch.Tensor, H_pose, H_landmark, columns) -> torch.Tensor:
    """``matrix H^T`` (B, n, 2K) for the sparse stacked Jacobian ``H`` (2K, n) whose block k
    is ``H_pose`` (B, K, 2, 3) on the pose and ``H_landmark`` (B, K, 2, 2) on state ``columns``
    (B, K, 2); ``matrix`` is (B, n, n)."""
    batch, n = matrix.shape[:2]
    k = columns.shape[1]
    picked = matrix.gather(2, columns.reshape(batch, 1, 2 * k).expand(batch, n, 2 * k)).view(batch, n, k, 2)
    x, y = picked[..., 0], picked[..., 1]  # (B, n, K); written out: a broadcast product-and-sum is 10x slower on a CPU
    h = H_landmark[:, None]  # (B, 1, K, 2, 2)
    landmark_part = torch.stack([x * h[..., 0, 0] + y * h[..., 0, 1], x * h[..., 1, 0] + y * h[..., 1, 1]], -1).reshape(
        batch, n, 2 * k
    )
    return torch.baddbmm(landmark_part, matrix[:, :, :POSE], H_pose.reshape(batch, 2 * k, POSE).transpose(1, 2))


def h_times(matrix: torch.Tensor, H_pose, H_landmark, columns) -> torch.Tensor:
    """``H matrix`` (B, 2K, m) for ``matrix`` (B, n, m) and the sparse ``H`` of :func:`times_h_transpose`."""
    batch, _, m = matrix.shape
    k = columns.shape[1]
    picked = matrix.gather(1, columns.reshape(batch, 2 * k, 1).expand(batch, 2 * k, m)).view(batch, k, 2, m)
    x, y = picked[:, :, 0], picked[:, :, 1]  # (B, K, m)
    h = H_landmark[..., None]  # (B, K, 2, 2, 1)
    landmark_part = torch.stack(
        [h[:, :, 0, 0] * x + h[:, :, 0, 1] * y, h[:, :, 1, 0] * x + h[:, :, 1, 1] * y], 2
    ).reshape(batch, 2 * k, m)
    return torch.baddbmm(landmark_part, H_pose.reshape(batch, 2 * k, POSE), matrix[:, :POSE])


def joint_innovation(covariance, H_pose, H_landmark, columns, noise):
    """``C = Sigma H^T`` (B, n, 2K) and the innovation covariance ``S = H C + R`` (B, 2K, 2K) of the
    stacked observations: Jacobian blocks as :func:`times_h_transpose`, diagonal measurement
    variances ``noise`` (B, 2K)."""
    cross = times_h_transpose(covariance, H_pose, H_landmark, columns)
    S = h_times(cross, H_pose, H_landmark, columns) + torch.diag_embed(noise)
    return cross, 0.5 * (S + S.transpose(-1, -2))


def joseph_update(mean, covariance, innovation, cross, S):
    """One joint EKF correction of ``mean`` (B, n) and ``covariance`` (B, n, n) by the stacked
    ``innovation`` (B, 2K) with ``cross`` and ``S`` of :func:`joint_innovation`. Rows whose
    Jacobian is zero (padding) change nothing.

    The Joseph form ``(I - K H) Sigma (I - K H)^T + K R K^T``, symmetric and positive
    semi-definite for any gain ``K``, expanded with ``C = Sigma H^T`` and ``S = H C + R`` to
    ``Sigma - K C^T - (C - K S) K^T``: two (n x 2K x n) products instead of three and no dense H.
    Returns the new mean and covariance."""
    # an env whose S is not numerically positive definite (a diverged estimate) skips this
    # correction instead of stopping the batch; no host read decides it
    cholesky, info = torch.linalg.cholesky_ex(S)
    failed = (info != 0)[:, None, None]
    cholesky = torch.where(failed, torch.eye(S.shape[-1], dtype=S.dtype, device=S.device), cholesky)
    gain = torch.cholesky_solve(cross.transpose(-1, -2), cholesky).transpose(-1, -2)  # (B, n, 2K)
    gain = torch.where(failed, 0.0, gain)
    mean = mean + (gain @ innovation[..., None]).squeeze(-1)
    residual = (
        cross - gain @ S
    )  # C - K S: zero for the exact gain, kept so that rounding in K cannot break symmetry or definiteness
    covariance = torch.baddbmm(covariance, gain, cross.transpose(-1, -2), alpha=-1)
    covariance = torch.baddbmm(covariance, residual, gain.transpose(-1, -2), alpha=-1)
    return mean, 0.5 * (covariance + covariance.transpose(-1, -2))


def inverse_observation(pose: torch.Tensor, ranges: torch.Tensor, bearing: torch.Tensor):
    """A landmark's position (..., 2) from ``pose`` (..., 3) and its (range, bearing) (...), and the
    Jacobians of that position w.r.t. the pose (..., 2, 3) and the measurement (..., 2, 2)."""
    angle = pose[..., 2] + bearing
    cos, sin = torch.cos(angle), torch.sin(angle)
    position = torch.stack([pose[..., 0] + ranges * cos, pose[..., 1] + ranges * sin], -1)
    r = ranges.clamp_min(fs.MIN_RANGE)  # the bearing's lever arm: a zero range would make it singular
    zero, one = torch.zeros_like(cos), torch.ones_like(cos)
    G_pose = torch.stack([torch.stack([one, zero, -ranges * sin], -1), torch.stack([zero, one, ranges * cos], -1)], -2)
    G_measurement = torch.stack([torch.stack([cos, -r * sin], -1), torch.stack([sin, r * cos], -1)], -2)
    return position, G_pose, G_measurement


class EKFSLAMLocaliser(Localiser):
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

    def initialise(self, rows, start_pose, tensordict):
        batch = tensordict.batch_size[0]
        if not self._initialised(batch):
            observed = tensordict.get("landmark_range").shape[-1]
            slots = self.max_landmarks or observed
            n = self.map_start + 2 * (slots + 1)
            device = start_pose.device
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
        distance = fs.mahalanobis_squared(innovation, (s11[:, None], s12[:, None], s22[:, None]))
        if self.tentative:  # a forgotten landmark leaves a hole
            used = self.sightings[:, :live] > 0
        else:
            used = torch.arange(live, device=z.device)[None, :] < self.slots_used[:, None]
        return distance.masked_fill(~used[:, None, :], math.inf)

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
            distance = fs.mahalanobis_squared(
                (innovation[..., 0], innovation[..., 1]), (own[..., 0, 0], own[..., 0, 1], own[..., 1, 1])
            )
            rejected = known & (distance > self.outlier_gate)
            self.dropped += rejected.sum(-1)
            known = known & ~rejected
            keep = known[..., None].expand(batch, k, 2).reshape(batch, 2 * k).to(S.dtype)
            cross = cross * keep[:, None, :]
            S = S * keep[:, :, None] * keep[:, None, :] + torch.diag_embed(1 - keep)
        innovation = torch.where(known[..., None], innovation, 0.0).view(batch, 2 * k)
        mean, covariance = joseph_update(self.mean[:, :n], self.covariance[:, :n, :n], innovation, cross, S)
        mean[:, 2] = wrap_angle(mean[:, 2])
        self.mean[:, :n] = mean
        self.covariance[:, :n, :n] = covariance

    def add_landmarks(self, z, target, new, n: int) -> None:
        """Append the landmarks first seen now at their map slots ``target`` (B, K): mean from the
        inverse observation model at the corrected pose, covariance and cross-covariances
        ``G_pose Sigma G_pose^T + G_z R G_z^T`` and ``G_pose Sigma_pose,:``."""
        batch, k = new.shape
        n_old = n  # already counts the new slots; their rows and columns are still zero
        # writes that must go nowhere go to the first slot no env uses (the spare slot M when all are used)
        spare = (n_old - self.map_start) // 2
        width = n_old + 2  # the used state and the spare slot
        position, G_pose, G_z = inverse_observation(self.mean[:, None, :POSE], z[..., 0], z[..., 1])
        mask = new[..., None, None].to(self.state_dtype)
        G_pose = G_pose * mask
        rows_of = landmark_columns(torch.where(new, target, spare), self.map_start).view(batch, 2 * k)
        R = torch.diag(torch.tensor([self.range_var, self.bearing_var], dtype=self.state_dtype, device=z.device))
        G_flat = G_pose.reshape(batch, 2 * k, POSE)
        cross = torch.bmm(G_flat, self.covariance[:, :POSE, :n_old])  # (B, 2K, n): G_pose Sigma_pose,:
        own = (G_z @ R @ G_z.transpose(-1, -2)) * mask  # (B, K, 2, 2)
        eye = torch.eye(k, dtype=self.state_dtype, device=z.device)
        block = torch.bmm(cross[:, :, :POSE], G_flat.transpose(1, 2))  # G_pose Sigma_pose G_pose^T
        block = block + (eye[None, :, None, :, None] * own[:, :, :, None, :]).reshape(batch, 2 * k, 2 * k)
        # each new landmark's row: cross-covariances with the state so far, then its block with this
        # step's other new landmarks; written as rows, then as columns (symmetric)
        rows = torch.zeros(batch, 2 * k, width, dtype=self.state_dtype, device=z.device)
        rows[:, :, :n_old] = cross
        rows.scatter_(2, rows_of[:, None, :].expand(batch, 2 * k, 2 * k), block)
        live = self.covariance[:, :width, :width]
        live.scatter_(1, rows_of[..., None].expand(batch, 2 * k, width), rows)
        live.scatter_(2, rows_of[:, None, :].expand(batch, width, 2 * k), rows.transpose(1, 2))
        self.mean.scatter_(1, rows_of, torch.where(new[..., None], position, 0.0).view(batch, 2 * k))
        self.mean[:, n_old:width] = 0.0
        self.first_map.scatter_(1, rows_of, torch.where(new[..., None], position, 0.0).view(batch, 2 * k))
        self.first_map[:, n_old:width] = 0.0
        live[:, n_old:width] = 0.0
        live[:, :, n_old:width] = 0.0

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
