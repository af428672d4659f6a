"""LandmarkNavEnv: the batched simulator. It alone knows the truth."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from failsafe_nav.sim.kinematics import INTEGRATORS
from failsafe_nav.sim.maps.base import MapGenerator
from failsafe_nav.sim.sensor import add_outliers, observe_landmarks
from failsafe_nav.sim.start_goal import EndpointRules, sample_endpoints


def reset_rows(tensordict: TensorDictBase | None, batch: int) -> torch.Tensor | None:
    """The env rows (1-D long) a reset starts anew, from the ``_reset`` mask TorchRL passes with a
    partial reset; None without a mask (every row). One host read (``nonzero``): resets may read."""
    reset = None if tensordict is None else tensordict.get("_reset", None)
    return None if reset is None else reset.reshape(batch).nonzero().squeeze(-1)


class LandmarkNavEnv(EnvBase):
    """A batch of ``num_envs`` unicycle robots among point landmarks that are also disc obstacles.

    Actions are indices into the product ``linear_velocities`` (m/s) x ``angular_velocities``
    (rad/s): index = i_linear * len(angular) + i_angular. The robot executes the commanded
    (v, w) plus Gaussian noise (``v_std`` m/s, ``w_std`` rad/s) for ``dt`` s; ``odometry``
    reports the commanded values, so integrating it drifts. The sensor measures range (m) and
    bearing (rad, robot frame) to every landmark within ``sensor_range`` m with Gaussian noise.
    A ``collision`` (terminal) is the true centre closer than ``landmark_radius + robot_radius``
    m to a landmark, or outside the map bounds. Reward is 0 here: reward shaping is a transform.

    The world need not be the filters' model (``world`` config group): ``integration`` "exact"
    (the arc the filters assume) or "euler"; ``speed_bias_std``, the standard deviation of a
    relative bias of the executed v and w drawn per episode (clipped to +-0.5: a wheel that is
    off by a few percent all episode); ``outlier_rate``, the probability that a visible reading
    is a uniform false return. Defaults are the filters' model, and then nothing extra is drawn.

    Each reset row gets a fresh map from ``map_generator`` and a start/goal pair obeying
    ``endpoint_rules``. Truth for metrics and recorders: ``landmarks``, ``landmark_mask``,
    ``bounds`` (buffers, batch first).
    """

    # what a checkpoint copies to continue mid-episode (failsafe_nav.training.snapshot)
    RUNTIME_STATE = (
        "pose",
        "goal",
        "landmarks",
        "landmark_mask",
        "bounds",
        "episode_pool",
        "pool_cursor",
        "last_observation",
        "rng",
        "speed_bias",
    )

    def __init__(
        self,
        map_generator: MapGenerator,
        num_envs: int = 32,
        dt: float = 0.25,
        sensor_range: float = 5.0,
        landmark_radius: float = 1.0,
        robot_radius: float = 0.0,
        v_std: float = 0.05,
        w_std: float = 0.05,
        range_std: float = 0.05,
        bearing_std: float = 0.02,
        linear_velocities: Sequence[float] = (1.0,),
        angular_velocities: Sequence[float] = (-2.0, -1.0, 0.0, 1.0, 2.0),
        endpoint_rules: EndpointRules | None = None,
        max_map_attempts: int = 50,
        episode_pool_size: int = 2048,
        integration: str = "exact",
        speed_bias_std: float = 0.0,
        outlier_rate: float = 0.0,
        device: torch.device | str = "cpu",
        seed: int | None = None,
    ):
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        if not linear_velocities or not angular_velocities:
            raise ValueError("linear_velocities and angular_velocities must be non-empty")
        if integration not in INTEGRATORS:
            raise ValueError(f"integration must be one of {sorted(INTEGRATORS)}, got {integration!r}")
        if speed_bias_std < 0 or not 0 <= outlier_rate < 1:
            raise ValueError(
                f"speed_bias_std must be >= 0 and outlier_rate in [0, 1), got {speed_bias_std}, {outlier_rate}"
            )
        self.integration = integration
        self.speed_bias_std, self.outlier_rate = float(speed_bias_std), float(outlier_rate)
        self._integrate = INTEGRATORS[integration]
        self.map_generator = map_generator
        self.num_envs = num_envs
        self.dt, self.sensor_range = float(dt), float(sensor_range)
        self.landmark_radius, self.robot_radius = float(landmark_radius), float(robot_radius)
        self.v_std, self.w_std = float(v_std), float(w_std)
        self.range_std, self.bearing_std = float(range_std), float(bearing_std)
        self.endpoint_rules = endpoint_rules or EndpointRules(sensor_range=self.sensor_range)
        self.max_map_attempts = max_map_attempts
        self.episode_pool_size = int(episode_pool_size)
        self.episode_pool: dict[str, torch.Tensor] | None = None
        self.pool_cursor = 0
        v = torch.tensor(list(linear_velocities), dtype=torch.float32)
        w = torch.tensor(list(angular_velocities), dtype=torch.float32)
        self.action_table = torch.cartesian_prod(v, w).to(self.device)  # (A, 2): index = i_v * len(w) + i_w
        self.num_landmark_slots = map_generator.max_landmarks

        b, slots = num_envs, self.num_landmark_slots
        zeros = dict(device=self.device)
        self.pose = torch.zeros(b, 3, **zeros)
        self.goal = torch.zeros(b, 2, **zeros)
        self.landmarks = torch.zeros(b, slots, 2, **zeros)
        self.landmark_mask = torch.zeros(b, slots, dtype=torch.bool, **zeros)
        self.bounds = torch.zeros(b, 4, **zeros)
        self.speed_bias = torch.zeros(b, 2, **zeros)  # relative bias of executed (v, w), per episode
        self.last_observation = None
        self.rng = torch.Generator(device=self.device)
        self._make_specs()
        self.set_seed(0 if seed is None else seed)

    @property
    def num_actions(self) -> int:
        return self.action_table.shape[0]

    def landmarks_in_range(self, positions: torch.Tensor) -> torch.Tensor:
        """(B, T) int: the real landmarks within ``sensor_range`` m of each of ``positions`` (B, T, 2) m."""
        near = torch.linalg.vector_norm(self.landmarks[:, None] - positions[:, :, None], dim=-1) <= self.sensor_range
        return (near & self.landmark_mask[:, None]).sum(-1)

    def _make_specs(self) -> None:
        b, slots, dev = self.num_envs, self.num_landmark_slots, self.device
        self.observation_spec = Composite(
            pose=Unbounded((b, 3), device=dev),
            odometry=Unbounded((b, 2), device=dev),
            landmark_range=Bounded(0.0, float("inf"), (b, slots), device=dev),
            landmark_bearing=Bounded(-torch.pi, torch.pi, (b, slots), device=dev),
            landmark_visible=Categorical(2, (b, slots), dtype=torch.bool, device=dev),
            goal=Unbounded((b, 2), device=dev),
            collision=Categorical(2, (b, 1), dtype=torch.bool, device=dev),
            shape=(b,),
            device=dev,
        )
        self.action_spec = Categorical(self.num_actions, shape=(b,), device=dev)
        self.reward_spec = Unbounded((b, 1), device=dev)
        self.done_spec = Composite(
            done=Categorical(2, (b, 1), dtype=torch.bool, device=dev),
            terminated=Categorical(2, (b, 1), dtype=torch.bool, device=dev),
            shape=(b,),
            device=dev,
        )

    def _set_seed(self, seed: int | None) -> None:
        self.rng.manual_seed(int(seed) if seed is not None else 0)
        self.episode_pool, self.pool_cursor = None, 0

    def _observation(self, rows: torch.Tensor | slice, odometry: torch.Tensor) -> dict:
        """Observation of ``rows`` after a move; ``collision`` from the same (true) ranges."""
        pose, landmarks, mask = self.pose[rows], self.landmarks[rows], self.landmark_mask[rows]
        scan = observe_landmarks(pose, landmarks, mask, self.sensor_range, self.range_std, self.bearing_std, self.rng)
        if self.outlier_rate > 0:
            scan = add_outliers(scan, self.outlier_rate, self.sensor_range, self.rng)
        gap = scan.true_range.masked_fill(~mask, float("inf"))
        hit = (gap < self.landmark_radius + self.robot_radius).any(-1)
        bounds = self.bounds[rows]
        outside = (pose[:, :2] < bounds[:, :2]).any(-1) | (pose[:, :2] > bounds[:, 2:]).any(-1)
        return {
            "pose": pose.clone(),
            "odometry": odometry,
            "landmark_range": scan.range,
            "landmark_bearing": scan.bearing,
            "landmark_visible": scan.visible,
            "goal": self.goal[rows].clone(),
            "collision": (hit | outside)[:, None],
        }

    def _generate_episodes(self, n: int) -> dict[str, torch.Tensor]:
        """``n`` fresh (map, start, goal) episodes, retrying maps whose endpoints fail."""
        parts: list[dict[str, torch.Tensor]] = []
        missing = n
        for _ in range(self.max_map_attempts):
            maps = self.map_generator.generate(missing, self.rng, self.device)
            if maps.num_slots != self.num_landmark_slots:
                raise ValueError(
                    f"{type(self.map_generator).__name__} returned {maps.num_slots} landmark slots, "
                    f"expected max_landmarks={self.num_landmark_slots}"
                )
            start, goal, ok = sample_endpoints(maps, self.endpoint_rules, self.rng)
            part = {
                "landmarks": maps.landmarks[ok],
                "landmark_mask": maps.mask[ok],
                "bounds": maps.bounds[ok],
                "pose": start[ok],
                "goal": goal[ok],
            }
            if self.speed_bias_std > 0:  # drawn only when asked for, so the default world's draws stay as they were
                bias = self.speed_bias_std * torch.randn(len(goal), 2, generator=self.rng, device=self.device)
                part["speed_bias"] = bias.clamp(-0.5, 0.5)[ok]
            parts.append(part)
            missing -= int(ok.sum())
            if missing == 0:
                return {key: torch.cat([p[key] for p in parts]) for key in parts[0]}
        raise RuntimeError(
            f"{type(self.map_generator).__name__} gave {missing} of {n} episode(s) no valid start/goal in "
            f"{self.max_map_attempts} attempts under {self.endpoint_rules}: loosen the endpoint rules "
            "(clearance, min_visible, distance band) or make the map denser"
        )

    def _new_episodes(self, rows: torch.Tensor) -> None:
        """Start the next episodes of the pool in ``rows`` (1-D long).

        Episodes are generated in chunks of ``episode_pool_size``: one vectorised call amortises
        map generation and endpoint sampling over many resets. The order is fixed by the seed.
        """
        taken = 0
        while taken < len(rows):
            if self.episode_pool is None or self.pool_cursor >= len(self.episode_pool["pose"]):
                self.episode_pool, self.pool_cursor = self._generate_episodes(max(self.episode_pool_size, 1)), 0
            count = min(len(rows) - taken, len(self.episode_pool["pose"]) - self.pool_cursor)
            target = rows[taken : taken + count]
            source = slice(self.pool_cursor, self.pool_cursor + count)
            for key, value in self.episode_pool.items():
                getattr(self, key)[target] = value[source]
            self.pool_cursor += count
            taken += count

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        rows = reset_rows(tensordict, self.num_envs) if self.last_observation is not None else None
        if rows is None:
            rows = torch.arange(self.num_envs, device=self.device)
        self._new_episodes(rows)
        n = len(rows)
        fresh = self._observation(rows, torch.zeros(n, 2, device=self.device))
        if self.last_observation is None:
            self.last_observation = TensorDict(fresh, batch_size=[self.num_envs], device=self.device)
        else:
            # A copy, not an in-place write: the previous step's output shares these tensors,
            # and its terminal rows must keep their values.
            last = self.last_observation.clone()
            last[rows] = TensorDict(fresh, batch_size=[n], device=self.device)
            self.last_observation = last
        out = self.last_observation.clone(recurse=False)
        out.set("done", torch.zeros(self.num_envs, 1, dtype=torch.bool, device=self.device))
        out.set("terminated", torch.zeros(self.num_envs, 1, dtype=torch.bool, device=self.device))
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        command = self.action_table[tensordict.get("action").reshape(self.num_envs)]  # (B, 2)
        noise = torch.randn(self.num_envs, 2, generator=self.rng, device=self.device)
        noise_std = torch.tensor([self.v_std, self.w_std], device=self.device)
        executed = command * (1 + self.speed_bias) + noise * noise_std
        self.pose = self._integrate(self.pose, executed[:, 0], executed[:, 1], self.dt)
        self.last_observation = TensorDict(
            self._observation(slice(None), command), batch_size=[self.num_envs], device=self.device
        )
        out = self.last_observation.clone(recurse=False)
        collision = out.get("collision")
        out.set("reward", torch.zeros(self.num_envs, 1, device=self.device))
        out.set("done", collision.clone())
        out.set("terminated", collision.clone())
        return out
