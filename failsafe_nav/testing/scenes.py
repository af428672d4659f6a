"""A scripted loop among landmarks: the localisers' accuracy benchmark, away from any policy."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDict

from failsafe_nav.localisation import DeadReckoningLocaliser, EKFSLAMLocaliser, ParticleFilterLocaliser
from failsafe_nav.sim.kinematics import INTEGRATORS, unicycle_step, wrap_angle
from failsafe_nav.sim.sensor import add_outliers, observe_landmarks


def ring(n: int, radius: float, phase: float = 0.0) -> torch.Tensor:
    """``n`` landmarks (n, 2) evenly on a circle of ``radius`` m round the origin."""
    angles = torch.arange(n) * 2 * math.pi / n + phase
    return torch.stack([radius * angles.cos(), radius * angles.sin()], -1)


def measurements(command: torch.Tensor, scan) -> TensorDict:
    """What a localiser sees of one step: the commanded ``odometry`` (B, 2) and the scan."""
    return TensorDict(
        {
            "odometry": command,
            "landmark_range": scan.range,
            "landmark_bearing": scan.bearing,
            "landmark_visible": scan.visible,
        },
        [command.shape[0]],
    )


def loop_landmarks() -> torch.Tensor:
    """8 landmarks, 2 m outside and inside a loop of radius 4 m."""
    return torch.cat([ring(4, 6.0), ring(4, 2.0, phase=math.pi / 4)])


class LoopScene:
    """``batch`` robots driving loops round the origin among ``landmarks``, with their truth:
    ``turn_every - 1`` straight steps at 1 m/s then one at w = 1 rad/s (a loop of radius
    ``turn_every`` m at dt = 0.25 s), executed with noise, observed within 5 m with noise."""

    def __init__(
        self, batch, landmarks, v_std=0.05, w_std=0.05, range_std=0.05, bearing_std=0.02, seed=0, turn_every=4, dt=0.25
    ):
        self.gen = torch.Generator().manual_seed(seed)
        self.turn_every, self.dt = turn_every, dt
        self.pose = torch.tensor([[turn_every * 1.0, 0.0, math.pi / 2]]).repeat(batch, 1)
        self.landmarks = landmarks.expand(batch, -1, -1)
        self.mask = torch.ones(self.landmarks.shape[:2], dtype=torch.bool)
        self.noise = (v_std, w_std, range_std, bearing_std)
        self.t = 0

    def step(self) -> TensorDict:
        """Move one step; the measurements the localiser sees (odometry and the scan)."""
        w = 1.0 if self.t % self.turn_every == self.turn_every - 1 else 0.0
        self.t += 1
        batch = self.pose.shape[0]
        command = torch.tensor([[1.0, w]]).repeat(batch, 1)
        v_std, w_std, range_std, bearing_std = self.noise
        executed = command + torch.randn(batch, 2, generator=self.gen) * torch.tensor([v_std, w_std])
        self.pose = unicycle_step(self.pose, executed[:, 0], executed[:, 1], self.dt)
        scan = observe_landmarks(self.pose, self.landmarks, self.mask, 5.0, range_std, bearing_std, self.gen)
        return measurements(command, scan)


@dataclass
class LoopErrors:
    particle_filter: float  # mean position error (m) over every step and robot: FastSLAM 1.0
    dead_reckoning: float
    particle_filter_max: float
    ekf_slam: float
    fastslam2: float  # the particle filter's default: FastSLAM 2.0 at 1.25x odometry noise


def loop_accuracy(batch: int = 32, steps: int = 500, num_particles: int = 100, seed: int = 1) -> LoopErrors:
    """Mean position error of FastSLAM 1.0 and 2.0, EKF-SLAM and dead reckoning on the same loops."""
    landmarks = loop_landmarks()
    scene = LoopScene(batch, landmarks, seed=seed)
    localisers = {
        "particle_filter": ParticleFilterLocaliser(
            num_particles=num_particles, dt=scene.dt, seed=seed, proposal="fastslam1", motion_noise_scale=1.0
        ),
        "fastslam2": ParticleFilterLocaliser(num_particles=num_particles, dt=scene.dt, seed=seed),
        "ekf_slam": EKFSLAMLocaliser(dt=scene.dt),
        "dead_reckoning": DeadReckoningLocaliser(dt=scene.dt),
    }
    empty = TensorDict({"landmark_range": torch.zeros(batch, len(landmarks))}, [batch])
    for localiser in localisers.values():
        localiser.start(torch.arange(batch), scene.pose.clone(), empty)
    errors = {name: [] for name in localisers}
    for _ in range(steps):
        measured = scene.step()
        for name, localiser in localisers.items():
            localiser.update(measured)
            errors[name].append((localiser.outputs(measured)["pose_estimate"][:, :2] - scene.pose[:, :2]).norm(dim=-1))
    stacked = {name: torch.stack(value) for name, value in errors.items()}
    return LoopErrors(
        float(stacked["particle_filter"].mean()),
        float(stacked["dead_reckoning"].mean()),
        float(stacked["particle_filter"].max()),
        float(stacked["ekf_slam"].mean()),
        float(stacked["fastslam2"].mean()),
    )


def cluster_landmarks(radius: float = 8.0) -> torch.Tensor:
    """4 landmarks in a 3 m square 2.5 m outside a loop of ``radius`` m, at its east side: all four
    in view near there, none for about three quarters of every lap."""
    centre = torch.tensor([radius + 2.5, 0.0])
    return centre + torch.tensor([[-1.5, -1.5], [-1.5, 1.5], [1.5, -1.5], [1.5, 1.5]])


def sparse_ring_landmarks(radius: float = 8.0) -> torch.Tensor:
    """6 landmarks on a ring 3 m outside a loop of ``radius`` m: one to three in view at a time."""
    return ring(6, radius + 3.0, phase=math.pi / 6)


class LongLoopScene:
    """``batch`` robots following a circle of ``radius`` m round the origin at 1 m/s for as long as
    asked, in a world that need not be the filters' model: ``integration`` "exact" or "euler",
    a per-robot relative wheel-speed bias ~ N(0, ``speed_bias_std``^2) on (v, w) (clipped to
    +-0.5), and outliers at ``outlier_rate``, with the simulator's own functions
    (:data:`INTEGRATORS`, :func:`add_outliers`). The driver steers by the true pose (a path
    follower, not a localiser), so every estimator sees the same kind of trajectory and keeps
    returning to the landmarks however large the odometry noise; the odometry reports the command.
    """

    def __init__(
        self,
        batch,
        landmarks,
        radius=8.0,
        v_std=0.05,
        w_std=0.05,
        range_std=0.05,
        bearing_std=0.02,
        integration="exact",
        speed_bias_std=0.0,
        outlier_rate=0.0,
        sensor_range=5.0,
        seed=0,
        dt=0.25,
    ):
        self.gen = torch.Generator().manual_seed(seed)
        self.radius, self.dt, self.sensor_range = float(radius), float(dt), float(sensor_range)
        self.integrate = INTEGRATORS[integration]
        self.pose = torch.tensor([[radius, 0.0, math.pi / 2]]).repeat(batch, 1)
        self.landmarks = landmarks.expand(batch, -1, -1)
        self.mask = torch.ones(self.landmarks.shape[:2], dtype=torch.bool)
        self.noise = (v_std, w_std, range_std, bearing_std)
        self.outlier_rate = float(outlier_rate)
        bias = torch.zeros(batch, 2)
        if speed_bias_std > 0:
            bias = speed_bias_std * torch.randn(batch, 2, generator=self.gen)
        self.speed_bias = bias.clamp(-0.5, 0.5)
        self.times_observed = torch.zeros(self.mask.shape, dtype=torch.long)

    def command(self) -> torch.Tensor:
        """(v, w) (B, 2) that steers the true pose back onto the circle, anticlockwise."""
        x, y, heading = self.pose.unbind(-1)
        radial_error = torch.sqrt(x * x + y * y) - self.radius
        tangent = torch.atan2(y, x) + math.pi / 2
        heading_error = wrap_angle(tangent - heading)
        w = 1.0 / self.radius + 1.5 * heading_error + 0.5 * radial_error
        return torch.stack([torch.ones_like(w), w.clamp(-1.5, 1.5)], -1)

    def step(self) -> TensorDict:
        """Move one step; the measurements the localiser sees (odometry and the scan)."""
        command = self.command()
        batch = self.pose.shape[0]
        v_std, w_std, range_std, bearing_std = self.noise
        executed = command * (1 + self.speed_bias) + torch.randn(batch, 2, generator=self.gen) * torch.tensor(
            [v_std, w_std]
        )
        self.pose = self.integrate(self.pose, executed[:, 0], executed[:, 1], self.dt)
        scan = observe_landmarks(
            self.pose, self.landmarks, self.mask, self.sensor_range, range_std, bearing_std, self.gen
        )
        if self.outlier_rate > 0:
            scan = add_outliers(scan, self.outlier_rate, self.sensor_range, self.gen)
        self.times_observed += scan.visible.long()
        return measurements(command, scan)
