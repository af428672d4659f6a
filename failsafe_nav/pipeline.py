"""Assembling the environment chain from a config."""

from __future__ import annotations

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig
from torchrl.envs import Compose, RewardSum, StepCounter, TransformedEnv

from failsafe_nav.sim.env import LandmarkNavEnv
from failsafe_nav.sim.start_goal import EndpointRules
from failsafe_nav.transforms import LandmarkBinning, RelativeGoal


def resolve_device(name: str) -> torch.device:
    """``auto`` picks CUDA when present, else CPU."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("device=cuda but no CUDA device is available: use device=auto or device=cpu")
    return torch.device(name)


def make_base_env(cfg: DictConfig, num_envs: int | None = None, seed: int | None = None, device=None) -> LandmarkNavEnv:
    """The bare simulator for ``cfg`` (truth only, no transforms)."""
    e = cfg.env
    rules = EndpointRules(
        sensor_range=e.sensor_range,
        min_visible=cfg.reward.min_landmarks,
        visibility_margin=e.endpoint_visibility_margin,
        clearance=e.start_clearance,
        min_distance=e.min_goal_distance,
        max_distance=e.max_goal_distance,
    )
    return LandmarkNavEnv(
        instantiate(cfg.map),
        num_envs=num_envs or e.num_envs,
        dt=e.dt,
        sensor_range=e.sensor_range,
        landmark_radius=e.landmark_radius,
        robot_radius=e.robot_radius,
        v_std=e.motion_noise.v_std,
        w_std=e.motion_noise.w_std,
        range_std=e.sensor_noise.range_std,
        bearing_std=e.sensor_noise.bearing_std,
        linear_velocities=list(e.linear_velocities),
        angular_velocities=list(e.angular_velocities),
        endpoint_rules=rules,
        integration=e.world.integration,
        speed_bias_std=e.world.speed_bias_std,
        outlier_rate=e.world.outlier_rate,
        device=device if device is not None else resolve_device(cfg.device),
        seed=cfg.seed if seed is None else seed,
    )


def seed_env(env: TransformedEnv, seed: int) -> None:
    """Seed the simulator and every transform that draws random numbers (``reseed``), so that a
    seed fixes the whole chain: TorchRL's ``TransformedEnv.set_seed`` seeds the base env only."""
    env.set_seed(seed)
    for transform in env.transform:
        if hasattr(transform, "reseed"):
            transform.reseed(seed)


def make_env(cfg: DictConfig, num_envs: int | None = None, seed: int | None = None, device=None) -> TransformedEnv:
    """The whole chain: simulator -> localiser -> relative goal -> binning -> step counter ->
    reward -> episode return, then the transforms the agent's modules need (a recurrent policy's
    primer). ``num_envs``/``seed``/``device`` override the config's."""
    base = make_base_env(cfg, num_envs, seed, device)
    e = cfg.env
    transforms = Compose(
        instantiate(cfg.localiser),
        RelativeGoal(),
        LandmarkBinning(
            e.n_bins,
            e.sensor_range,
            e.normalise_observation,
            e.goal_distance_scale,
            e.observe_uncertainty,
            e.uncertainty_scale,
        ),
        StepCounter(max_steps=e.max_steps),
        instantiate(cfg.reward),
        RewardSum(),
        *agent_env_transforms(cfg),
    )
    return TransformedEnv(base, transforms)


def agent_env_transforms(cfg: DictConfig) -> list:
    """:meth:`Agent.env_transforms` of the learning agent ``cfg.agent`` selects; none for a planner."""
    from failsafe_nav.agents.base import Agent, agent_class

    agent = cfg.get("agent")
    if not isinstance(agent, DictConfig) or "_target_" not in agent:
        return []
    cls = agent_class(agent)
    return cls.env_transforms(agent) if isinstance(cls, type) and issubclass(cls, Agent) else []
