"""Assembling the environment chain from a config."""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
from omegaconf import DictConfig
from torchrl.envs import Compose, RewardSum, StepCounter, TransformedEnv

from failsafe_nav.agents.base import Agent, agent_class
from failsafe_nav.arguments import build_from, import_class
from failsafe_nav.sim.env import LandmarkNavEnv
from failsafe_nav.sim.start_goal import EndpointRules
from failsafe_nav.transforms import LandmarkBinning, MappedLandmarkBinning, RelativeGoal


def resolve_device(name: str) -> torch.device:
    """``auto`` picks CUDA when present, else CPU."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("device=cuda but no CUDA device is available: use device=auto or device=cpu")
    return torch.device(name)


def set_torch_threads(requested: int) -> int:
    """Set torch's intra-op threads to ``train.num_threads`` (0: torch's default), capped by an
    ``OMP_NUM_THREADS`` in the environment: a scheduler's, or a test runner's whose parallel workers
    share the cores (two processes of two threads each on two cores run the learner 3-5x slower
    than one thread each). Returns the number set."""
    limit = os.environ.get("OMP_NUM_THREADS", "")
    threads = requested if requested > 0 else torch.get_num_threads()
    if limit.isdigit() and int(limit) > 0:
        threads = min(threads, int(limit))
    torch.set_num_threads(threads)
    return threads


def make_base_env(
    cfg: DictConfig, num_envs: int | None = None, seed: int | None = None, device=None, map_generator=None
) -> LandmarkNavEnv:
    """The bare simulator for ``cfg`` (truth only, no transforms); ``map_generator`` is built from
    ``cfg.map`` when not given (generators hold no state, so one serves every env of a run)."""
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
        map_generator if map_generator is not None else build_from(cfg.map),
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


@dataclass(frozen=True)
class RunParts:
    """What a config builds, each class resolved once (issue 27): the learning agent's class (None for
    an oracle planner), the localiser's and the reward's, the map generator (built once: it holds no
    state), and :meth:`env`, the chain factory every env of the run comes from (training, validation,
    evaluation, the memory check)."""

    cfg: DictConfig
    agent_class: type | None
    localiser_class: type
    reward_class: type
    map_generator: object

    def env(
        self, num_envs: int | None = None, seed: int | None = None, device=None, training: bool = False
    ) -> TransformedEnv:
        """The whole chain: simulator -> localiser -> relative goal -> binning (-> the mapped landmarks,
        with ``env.observe_map``) -> step counter ->
        reward -> episode return, then the transforms the agent's modules need (a recurrent policy's
        primer) and, with ``training``, those of its training alone (an asymmetric critic's privileged
        state). ``num_envs``/``seed``/``device`` override the config's."""
        cfg = self.cfg
        base = make_base_env(cfg, num_envs, seed, device, self.map_generator)
        e = cfg.env
        mapped = (
            [MappedLandmarkBinning(e.n_bins, e.sensor_range, e.map_range, e.uncertainty_scale)] if e.observe_map else []
        )
        transforms = Compose(
            build(self.localiser_class, cfg.localiser),
            RelativeGoal(),
            LandmarkBinning(
                e.n_bins,
                e.sensor_range,
                e.normalise_observation,
                e.goal_distance_scale,
                e.observe_uncertainty,
                e.uncertainty_scale,
            ),
            *mapped,
            StepCounter(max_steps=e.max_steps),
            build(self.reward_class, cfg.reward),
            RewardSum(),
            *(self.agent_class.env_transforms(cfg.agent) if self.agent_class is not None else []),
            *(self.agent_class.training_transforms(cfg.agent) if training and self.agent_class is not None else []),
        )
        return TransformedEnv(base, transforms)


def build(cls: type, node: DictConfig):
    """``cls`` built from its flat option ``node`` (what ``instantiate`` does, with the class already
    resolved: a localiser's or a reward's arguments are plain values)."""
    return cls(**{k: v for k, v in node.items() if not (isinstance(k, str) and k.startswith("_"))})


def run_parts(cfg: DictConfig) -> RunParts:
    """The :class:`RunParts` of ``cfg``: its ``_target_`` classes resolved here, once."""
    agent = cfg.get("agent")
    learner = agent_class(agent) if isinstance(agent, DictConfig) and "_target_" in agent else None
    learner = learner if isinstance(learner, type) and issubclass(learner, Agent) else None
    return RunParts(
        cfg,
        learner,
        import_class(cfg.localiser._target_, "localiser"),
        import_class(cfg.reward._target_, "reward"),
        build_from(cfg.map),
    )


def make_env(cfg: DictConfig, num_envs: int | None = None, seed: int | None = None, device=None) -> TransformedEnv:
    """The whole env chain of ``cfg`` (:meth:`RunParts.env`)."""
    return run_parts(cfg).env(num_envs, seed, device)
