"""Dataclass schemas for every config group, registered in Hydra's ConfigStore.

Each YAML option in ``conf/<group>/`` lists its schema first in its defaults
(``/schema/<group>/<name>@_here_``), so types are enforced and misspelt keys fail. The schemas live in
their own ``schema/`` groups so that they are never offered, or selectable, as options of a group.
Fields carry range checks (see ``checks.py``)
that :func:`failsafe_nav.config.validate` runs at start-up.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore

from failsafe_nav.config.checks import (
    at_least,
    checked,
    each_in_unit_interval_open,
    each_probability_positive,
    non_empty,
    non_negative,
    one_of,
    positive,
    probability,
    unit_interval_open,
)


@dataclass
class MotionNoiseConfig:
    v_std: float = checked(0.05, non_negative())  # m/s, executed linear velocity noise
    w_std: float = checked(0.05, non_negative())  # rad/s, executed angular velocity noise


@dataclass
class SensorNoiseConfig:
    range_std: float = checked(0.05, non_negative())  # m
    bearing_std: float = checked(0.02, non_negative())  # rad


@dataclass
class WorldConfig:
    """How the simulated world departs from the filters' model (config group ``world``)."""

    integration: str = checked("exact", one_of("exact", "euler"))  # exact: the arc the filters assume
    speed_bias_std: float = checked(0.0, non_negative())  # relative bias of executed v and w, drawn per episode
    outlier_rate: float = checked(0.0, unit_interval_open())  # share of visible readings replaced by false returns


@dataclass
class EnvConfig:
    num_envs: int = checked(32, at_least(1))
    dt: float = checked(0.25, positive())  # s
    max_steps: int = checked(200, at_least(1))
    sensor_range: float = checked(5.0, positive())  # m
    landmark_radius: float = checked(1.0, non_negative())  # m
    robot_radius: float = checked(0.0, non_negative())  # m
    motion_noise: MotionNoiseConfig = field(default_factory=MotionNoiseConfig)
    sensor_noise: SensorNoiseConfig = field(default_factory=SensorNoiseConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    linear_velocities: list[float] = checked([1.0], non_empty())  # m/s
    angular_velocities: list[float] = checked([-2.0, -1.0, 0.0, 1.0, 2.0], non_empty())  # rad/s
    n_bins: int = checked(36, at_least(1))
    normalise_observation: bool = True
    goal_distance_scale: float = checked(10.0, positive())  # m
    start_clearance: float = checked(2.0, non_negative())  # m from any landmark centre
    min_goal_distance: float = checked(5.0, non_negative())  # m
    max_goal_distance: float = checked(12.0, positive())  # m
    endpoint_visibility_margin: float = checked(1.0, non_negative())  # m inside the sensor range
    # append the belief's position std / uncertainty_scale (clipped to [0, 1]) and the ESS fraction
    observe_uncertainty: bool = False
    # m: 1 m, twice the goal tolerance, is where a belief can no longer tell arrival from a miss, so
    # the clip loses nothing a policy could use; the filters' spreads here (0.02-0.3 m) stay well inside
    uncertainty_scale: float = checked(1.0, positive())


@dataclass
class ScatterMapConfig:
    _target_: str = "failsafe_nav.sim.maps.ScatterMap"
    size: float = checked(30.0, positive())
    min_landmarks: int = checked(35, at_least(0))
    max_landmarks: int = checked(50, at_least(1))


@dataclass
class ClustersMapConfig:
    _target_: str = "failsafe_nav.sim.maps.ClustersMap"
    size: float = checked(30.0, positive())
    min_clusters: int = checked(3, at_least(1))
    max_clusters: int = checked(6, at_least(2))
    cluster_std: float = checked(3.0, positive())
    min_gap: float = checked(6.0, non_negative())
    max_gap: float = checked(9.0, non_negative())
    min_landmarks: int = checked(15, at_least(0))
    max_landmarks: int = checked(30, at_least(1))


@dataclass
class PerimeterMapConfig:
    _target_: str = "failsafe_nav.sim.maps.PerimeterMap"
    size: float = checked(30.0, positive())
    min_vertices: int = checked(5, at_least(3))
    max_vertices: int = checked(8, at_least(3))
    min_radius: float = checked(7.0, positive())
    max_radius: float = checked(12.0, positive())
    spacing: float = checked(3.2, positive())
    jitter: float = checked(0.3, non_negative())
    max_landmarks: int = checked(40, at_least(1))


@dataclass
class CorridorMapConfig:
    _target_: str = "failsafe_nav.sim.maps.CorridorMap"
    segments: int = checked(3, at_least(1))
    min_length: float = checked(6.0, positive())
    max_length: float = checked(10.0, positive())
    min_turn: float = checked(0.5, non_negative())  # rad
    max_turn: float = checked(1.4, non_negative())  # rad
    half_width: float = checked(3.0, positive())
    spacing: float = checked(2.5, positive())
    margin: float = checked(5.0, non_negative())
    max_landmarks: int = checked(40, at_least(2))


@dataclass
class StraitMapConfig:
    _target_: str = "failsafe_nav.sim.maps.StraitMap"
    # m of the straight line that sees no landmark; 2-8 m chosen on validation episodes so that the
    # shortest path under EKF-SLAM succeeds in at most 60% (docs/route_choice.md; 4-12 m left ~20% to any route)
    min_open: float = checked(2.0, non_negative())
    max_open: float = checked(8.0, non_negative())
    sensor_range: float = "${env.sensor_range}"  # type: ignore[assignment]
    min_shore_landmarks: int = checked(3, at_least(2))  # the endpoint rules ask for 2 in view
    max_shore_landmarks: int = checked(5, at_least(2))
    shore_radius: float = checked(2.5, positive())  # m behind each endpoint (>= env.start_clearance)
    detour_probability: float = checked(0.5, probability())  # share of scenes with the landmark chain
    min_detour_offset: float = checked(6.0, positive())  # m from the line to the chain (> sensor range)
    max_detour_offset: float = checked(9.0, positive())
    min_spacing: float = checked(2.0, positive())  # m between chain landmarks
    max_spacing: float = checked(3.0, positive())
    margin: float = checked(5.0, non_negative())
    max_landmarks: int = checked(40, at_least(4))


@dataclass
class InletMapConfig:
    _target_: str = "failsafe_nav.sim.maps.InletMap"
    min_open: float = checked(2.0, non_negative())  # m of the mouth line that sees no landmark
    max_open: float = checked(8.0, non_negative())
    sensor_range: float = "${env.sensor_range}"  # type: ignore[assignment]
    min_depth: float = checked(8.0, positive())  # m from the mouth to the head
    max_depth: float = checked(12.0, positive())
    min_spacing: float = checked(2.0, positive())  # m between wall landmarks
    max_spacing: float = checked(3.0, positive())
    jitter: float = checked(0.3, non_negative())  # m
    head_probability: float = checked(0.5, probability())  # share of scenes whose head is walled
    margin: float = checked(5.0, non_negative())
    max_landmarks: int = checked(40, at_least(4))


@dataclass
class IslandsMapConfig:
    _target_: str = "failsafe_nav.sim.maps.IslandsMap"
    # m of the straight line that sees no landmark; 2-8 m chosen on validation episodes so that the
    # shortest path under EKF-SLAM succeeds in at most 60% (docs/route_choice.md; 4-12 m left ~20% to any route)
    min_open: float = checked(2.0, non_negative())
    max_open: float = checked(8.0, non_negative())
    sensor_range: float = "${env.sensor_range}"  # type: ignore[assignment]
    min_shore_landmarks: int = checked(3, at_least(2))
    max_shore_landmarks: int = checked(4, at_least(2))
    min_hop: float = checked(3.5, positive())  # m between islands
    max_hop: float = checked(5.0, positive())
    min_offset: float = checked(6.5, positive())  # m from the line to an island's centre
    max_offset: float = checked(8.0, positive())
    gap_probability: float = checked(0.4, probability())  # share of scenes with an island missing
    margin: float = checked(5.0, non_negative())
    max_landmarks: int = checked(40, at_least(4))


@dataclass
class MixedMapConfig:
    _target_: str = "failsafe_nav.sim.maps.MixedMap"
    components: dict[str, Any] = field(default_factory=dict)
    weights: dict[str, float] = field(default_factory=dict)


@dataclass
class FileMapConfig:
    _target_: str = "failsafe_nav.sim.maps.FileMap"
    path: str = ""
    sensor_range: float = "${env.sensor_range}"  # type: ignore[assignment]
    landmark_radius: float = "${env.landmark_radius}"  # type: ignore[assignment]


@dataclass
class GroundTruthConfig:
    _target_: str = "failsafe_nav.localisation.GroundTruthLocaliser"


@dataclass
class DeadReckoningConfig:
    _target_: str = "failsafe_nav.localisation.DeadReckoningLocaliser"
    dt: float = "${env.dt}"  # type: ignore[assignment]
    v_std: float = "${env.motion_noise.v_std}"  # type: ignore[assignment]  # the assumed noise behind pose_covariance
    w_std: float = "${env.motion_noise.w_std}"  # type: ignore[assignment]
    motion_noise_scale: float = checked(1.0, non_negative())  # assumed odometry noise relative to v_std, w_std


@dataclass
class ParticleFilterConfig:
    _target_: str = "failsafe_nav.localisation.ParticleFilterLocaliser"
    num_particles: int = checked(100, at_least(1))
    dt: float = "${env.dt}"  # type: ignore[assignment]
    v_std: float = "${env.motion_noise.v_std}"  # type: ignore[assignment]  # the filter's assumed noise
    w_std: float = "${env.motion_noise.w_std}"  # type: ignore[assignment]
    range_std: float = "${env.sensor_noise.range_std}"  # type: ignore[assignment]
    bearing_std: float = "${env.sensor_noise.bearing_std}"  # type: ignore[assignment]
    resample_threshold: float = checked(0.5, probability())
    resampling: str = checked("systematic", one_of("systematic", "stratified", "multinomial"))
    association: str = checked("known", one_of("known", "nearest"))
    max_landmarks: int = checked(0, at_least(0))  # map slots per particle; 0 = the env's landmark slots
    initial_position_std: float = checked(0.0, non_negative())  # m
    initial_heading_std: float = checked(0.0, non_negative())  # rad
    seed: int = "${seed}"  # type: ignore[assignment]
    compile: bool = False  # torch.compile the update: ~3x faster steps after ~30 s of compilation
    # FastSLAM 2.0 with 1.25x the odometry noise: the lowest-RMSE P = 100 setting with >= 80% of steps
    # inside the NEES 95% bound on the validation episodes (docs/estimators.md); fastslam1 never got there
    proposal: str = checked("fastslam2", one_of("fastslam1", "fastslam2"))
    motion_noise_scale: float = checked(1.25, non_negative())  # assumed odometry noise relative to v_std, w_std
    # resample without reading a count back (every env's ancestors, masked): null = on any device but the CPU
    sync_free: bool | None = None


@dataclass
class EKFSLAMConfig:
    _target_: str = "failsafe_nav.localisation.EKFSLAMLocaliser"
    dt: float = "${env.dt}"  # type: ignore[assignment]
    v_std: float = "${env.motion_noise.v_std}"  # type: ignore[assignment]  # the filter's assumed noise
    w_std: float = "${env.motion_noise.w_std}"  # type: ignore[assignment]
    range_std: float = "${env.sensor_noise.range_std}"  # type: ignore[assignment]
    bearing_std: float = "${env.sensor_noise.bearing_std}"  # type: ignore[assignment]
    association: str = checked("known", one_of("known", "nearest"))
    max_landmarks: int = checked(0, at_least(0))  # map slots per env; 0 = the env's landmark slots
    motion_noise_scale: float = checked(1.0, non_negative())  # assumed odometry noise relative to v_std, w_std
    dtype: str = checked("float64", one_of("float32", "float64"))  # of the filter's state
    # "standard", "first_estimates" (FEJ-EKF) or "observability_constrained" (OC-EKF): see EKFSLAMLocaliser
    jacobians: str = checked(
        "observability_constrained", one_of("standard", "first_estimates", "observability_constrained")
    )
    reanchor_distance: float = checked(1.0, non_negative())  # m; FEJ/OC first estimates moved past it (0 = never)
    # chi-square (2 dof) beyond which known association drops a reading as a false return; 0 = never
    outlier_gate: float = checked(18.42, non_negative())
    # prior std of the relative wheel-speed bias the filter estimates (0 = no bias state): told the
    # world's, as it is told the noise
    odometry_bias_std: float = "${env.world.speed_bias_std}"  # type: ignore[assignment]
    # m/sqrt(s), isotropic: motion the unicycle model cannot explain (chosen on validation episodes)
    position_noise_std: float = checked(0.01, non_negative())


@dataclass
class RewardConfig:
    _target_: str = "failsafe_nav.transforms.FailsafeReward"
    r_lost: float = -300.0
    r_collision: float = -300.0
    r_goal: float = 600.0
    distance_factor: float = checked(10.0, non_negative())
    goal_tolerance: float = checked(0.5, positive())  # m
    min_landmarks: int = checked(2, at_least(0))
    terminate_on_lost: bool = True
    penalise_lost: bool = True
    # believed arrival also needs P(true distance < goal_tolerance) >= goal_confidence under the
    # Gaussian belief; 0 = the paper's test
    goal_confidence: float = checked(0.0, unit_interval_open())
    # how that probability is tested: exact (the full 2x2 covariance, transforms/arrival.py) or bound
    # (the conservative largest-std bound of the figures before 2026-12)
    arrival_test: str = checked("exact", one_of("exact", "bound"))
    # belief shaping of the last case (any reward; it reads pose_covariance): reward per m the belief's
    # largest std shrinks, and a cost per step and per m of std above spread_threshold m (0.25 m: the
    # widest belief at which the 50% goal-confidence stop still accepts a believed distance of 0.2 m)
    uncertainty_factor: float = checked(0.0, non_negative())
    spread_cost: float = checked(0.0, non_negative())
    spread_threshold: float = checked(0.25, non_negative())


@dataclass
class BeliefRewardConfig(RewardConfig):
    _target_: str = "failsafe_nav.transforms.BeliefReward"
    # m: lost when the belief's largest position std exceeds it. 0.3 m is the 99th percentile of
    # EKF-SLAM's std along the default policy's paths on the validation episodes (0.5% of steps
    # above it; docs/failsafe.md): it flags the excursions and leaves ordinary driving alone
    max_position_std: float = checked(0.3, non_negative())


@dataclass
class QLearningConfig:
    """What DQN and its recurrent variant share: targets, exploration, replay and updates."""

    double_dqn: bool = True
    gamma: float = checked(0.99, probability())
    lr: float = checked(1e-4, positive())
    batch_size: int = checked(128, at_least(1))
    buffer_size: int = checked(1_000_000, at_least(1))
    loss_function: str = checked("smooth_l1", one_of("l2", "l1", "smooth_l1"))
    target_update: str = checked("soft", one_of("soft", "hard"))
    tau: float = checked(0.005, probability())  # soft update rate
    hard_update_interval: int = checked(1000, at_least(1))  # gradient steps
    eps_init: float = checked(1.0, probability())
    eps_end: float = checked(0.05, probability())
    eps_anneal_frames: int = checked(250_000, at_least(1))
    grad_clip: float = checked(10.0, positive())
    reward_scale: float = checked(0.01, positive())  # applied to sampled rewards before the loss
    init_random_frames: int = checked(10_000, at_least(0))  # uniformly random actions before learning starts
    updates_per_batch: int = checked(8, at_least(0))  # gradient steps per collector batch
    checkpoint_replay_buffer: bool = True  # latest.pt holds the replay buffer while training: resume loses nothing
    # a finished run's latest.pt keeps it too (hundreds of MB; then training it longer stays exact)
    keep_replay_buffer: bool = False


@dataclass
class DQNConfig(QLearningConfig):
    """The paper's DQN (agents/dqn.py): double DQN, n-step returns, an epsilon-greedy policy."""

    _target_: str = "failsafe_nav.agents.DQNAgent"
    name: str = "dqn"
    hidden_sizes: list[int] = checked([512, 512], non_empty())
    dueling: bool = False
    n_steps: int = checked(3, at_least(1))  # n-step returns (TorchRL MultiStep); 1 = plain DQN


@dataclass
class DRQNConfig(QLearningConfig):
    """Recurrent DQN (agents/drqn.py): encoder -> LSTM/GRU -> Q head, trained on stored sequences."""

    _target_: str = "failsafe_nav.agents.DRQNAgent"
    name: str = "drqn"
    hidden_size: int = checked(256, at_least(1))  # encoder, cell and head width
    cell: str = checked("lstm", one_of("lstm", "gru"))
    sequence_length: int = checked(16, at_least(1))  # steps per stored sequence (<= env.max_steps)
    batch_size: int = checked(32, at_least(1))  # sequences per gradient step
    buffer_size: int = checked(200_000, at_least(1))  # steps


@dataclass
class PPOConfig:
    """Clipped PPO with GAE (agents/ppo.py): learns from each on-policy batch, then drops it."""

    _target_: str = "failsafe_nav.agents.PPOAgent"
    name: str = "ppo"
    # of the policy and of the value network; 128-128 ties 256-256 on the ground-truth task's validation
    # episodes in 0.6 of the time but loses on the main job's (best 3-49% against 52-62% over 3 seeds)
    hidden_sizes: list[int] = checked([256, 256], non_empty())
    activation: str = checked("tanh", one_of("tanh", "relu"))
    gamma: float = checked(0.99, probability())
    gae_lambda: float = checked(0.95, probability())
    clip_epsilon: float = checked(0.2, positive())
    # epochs, minibatch_size and entropy_coeff chosen on the validation episodes of the ground-truth
    # task (seed 0, 1M frames: 80% against 72-78% for 4 epochs of 1024, lr 1e-3, an l2 critic,
    # entropy 0 at lr 1e-4, and 128 envs; docs/agents.md)
    epochs: int = checked(10, at_least(1))  # passes over each batch
    minibatch_size: int = checked(512, at_least(1))  # frames per gradient step (<= train.frames_per_batch)
    entropy_coeff: float = checked(0.003, non_negative())
    critic_coeff: float = checked(0.5, non_negative())
    critic_loss: str = checked("smooth_l1", one_of("l2", "l1", "smooth_l1"))
    normalize_advantage: bool = True  # per minibatch
    lr: float = checked(3e-4, positive())
    grad_clip: float = checked(0.5, positive())
    reward_scale: float = checked(0.01, positive())  # applied to the batch's rewards before GAE


@dataclass
class CoastalPlannerConfig:
    """An oracle planner on the true map (agents/planner.py): evaluated, never trained."""

    _target_: str = "failsafe_nav.agents.planner.CoastalPlanner"
    name: str = "coastal_planner"
    linear_velocities: Any = "${env.linear_velocities}"  # m/s (interpolated lists are typed Any)
    angular_velocities: Any = "${env.angular_velocities}"  # rad/s
    dt: float = "${env.dt}"  # type: ignore[assignment]
    resolution: float = checked(0.25, positive())  # m per grid cell
    clearance: float = checked(1.4, non_negative())  # m from landmark centres (their discs are 1 m)
    visibility_range: float = "${env.sensor_range}"  # type: ignore[assignment]
    min_landmarks: int = "${reward.min_landmarks}"  # type: ignore[assignment]
    # extra cost per m of cells that see too few landmarks; 1 chosen on validation episodes of the new
    # families (47.7% mean success against 46.0% for 3 and 34.0% for 0, the shortest path; docs/route_choice.md)
    blind_cost: float = checked(1.0, non_negative())
    lookahead_steps: int = checked(4, at_least(1))
    # obstacles grown by this many belief stds while following; 2 chosen on the validation episodes of
    # the families (52.7% mean success against 48.7% for 1 and 47.7% for 0; docs/route_choice.md)
    belief_margin: float = checked(2.0, non_negative())


@dataclass
class BeliefPlannerConfig(CoastalPlannerConfig):
    """The belief-space planner (agents/belief_planner.py): an oracle, evaluated, never trained."""

    _target_: str = "failsafe_nav.agents.belief_planner.BeliefSpacePlanner"
    name: str = "belief_planner"
    predictor: Any = None  # an EKF-SLAM config (the option's defaults: /localiser@predictor: ekf_slam)
    goal_tolerance: float = "${reward.goal_tolerance}"  # type: ignore[assignment]
    # blind costs of the candidate coastal plans (each also forced to either side with both_sides)
    candidate_blind_costs: list[float] = checked([0.0, 1.0, 3.0, 10.0], non_empty())
    both_sides: bool = True
    max_route_steps: int = "${env.max_steps}"  # type: ignore[assignment]


@dataclass
class TrainConfig:
    total_frames: int = checked(1_000_000, at_least(1))
    frames_per_batch: int = checked(256, at_least(1))
    validation_every_frames: int = checked(125_000, at_least(0))  # 0: only at the end
    validation_episodes: int = checked(200, at_least(1))  # validation episodes
    validation_seed: int = 12345  # validation episodes: periodic evaluation and the choice of best.pt
    keep_best: bool = True  # report (and load by default) the weights with the best validation success
    checkpoint_every_frames: int = checked(250_000, at_least(0))
    auto_resume: bool = True  # an output dir holding this run's latest.pt (requeued job) continues it
    log_every_batches: int = checked(10, at_least(1))
    progress_bar: bool = True
    num_threads: int = checked(1, at_least(0))  # torch threads; 0 keeps torch's default
    # TorchRL's collector options for a GPU: torch.compile the exploring policy, capture it in a
    # CUDA graph (a CUDA device only), leave out the collector's CUDA synchronisations
    compile_policy: bool = False
    cudagraph_policy: bool = False
    no_cuda_sync: bool = False


@dataclass
class EvalConfig:
    """The held-out evaluation: at the end of training and in ``failsafe_nav.evaluate``."""

    episodes: int = checked(100, at_least(1))
    seed: int = 54321  # held-out episodes, distinct from train.validation_seed
    trace_episodes: int = checked(5, at_least(0))  # first episodes kept step by step (trajectories.npz)
    # every stop rule scored from one rollout with the arrival test off (evaluation/stop_rules.py): the
    # paper's plain rule and the exact test at each confidence; [] turns the scoring off
    stop_confidences: list[float] = checked([0.3, 0.5, 0.7, 0.8, 0.9, 0.95], each_in_unit_interval_open())
    # success is reported at each of these false-goal rates, the confidence chosen on the validation episodes
    false_goal_budgets: list[float] = checked([0.05, 0.10], each_probability_positive())
    # those validation episodes (eval.episodes of them): a seed other than eval.seed
    stop_validation_seed: int = "${train.validation_seed}"  # type: ignore[assignment]
    # extra localisers to evaluate the final policy under, name -> localiser config; fill it with
    # a defaults entry such as ``/localiser@eval.under.particle_filter: particle_filter``
    under: dict[str, Any] = field(default_factory=dict)
    # extra maps to evaluate the final policy on (with the run's localiser), name -> map config;
    # e.g. ``/map@eval.maps.crossing: file`` and ``eval.maps.crossing.path``
    maps: dict[str, Any] = field(default_factory=dict)


@dataclass
class RecorderConfig:
    """Rerun recordings of the first evaluation episodes (``recordings/*.rrd``)."""

    backend: str = checked("rerun", one_of("rerun", "none"))
    episodes: int = checked(5, at_least(0))
    particles: bool = True  # log the particle cloud each step
    rays: bool = True  # log a ray to every visible landmark each step


@dataclass
class LoggerConfig:
    backend: str = checked("csv", one_of("csv", "tensorboard", "wandb", "none"))
    project: str = "failsafe_nav"


@dataclass
class Config:
    seed: int = 0
    device: str = checked("auto", one_of("auto", "cpu", "cuda"))
    env: EnvConfig = field(default_factory=EnvConfig)
    map: Any = None
    localiser: Any = None
    reward: Any = None  # typed by its option's schema, or by its class's (validate.apply_class_schemas)
    agent: Any = None  # typed by its option's schema (dqn, ppo), or by its class's; oracle planners evaluate only
    train: TrainConfig = field(default_factory=TrainConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    recorder: RecorderConfig = field(default_factory=RecorderConfig)
    checkpoint: str | None = None  # failsafe_nav.evaluate: a run dir or a checkpoint file
    resume: str | None = None  # failsafe_nav.train: a run dir to continue in place


SCHEMAS = {
    "env": {"default": EnvConfig},
    "map": {
        "scatter": ScatterMapConfig,
        "clusters": ClustersMapConfig,
        "perimeter": PerimeterMapConfig,
        "corridor": CorridorMapConfig,
        "strait": StraitMapConfig,
        "inlet": InletMapConfig,
        "islands": IslandsMapConfig,
        "mixed": MixedMapConfig,
        "file": FileMapConfig,
    },
    "localiser": {
        "ground_truth": GroundTruthConfig,
        "dead_reckoning": DeadReckoningConfig,
        "particle_filter": ParticleFilterConfig,
        "ekf_slam": EKFSLAMConfig,
    },
    "reward": {"failsafe": RewardConfig, "belief": BeliefRewardConfig},
    "agent": {
        "dqn": DQNConfig,
        "drqn": DRQNConfig,
        "ppo": PPOConfig,
        "coastal_planner": CoastalPlannerConfig,
        "belief_planner": BeliefPlannerConfig,
    },
    "train": {"default": TrainConfig},
    "logger": {"default": LoggerConfig},
    "eval": {"default": EvalConfig},
    "recorder": {"default": RecorderConfig},
}


# groups built by instantiate whose schema nodes accept keys beyond their fields, so that an option
# inheriting a project option (``defaults: [failsafe]``) can add its own class's arguments; every key
# is then checked against the class's arguments at start-up (validate.check_unknown_keys)
OPEN_GROUPS = ("map", "localiser", "reward")


def _stored(group: str, node: type):
    if group not in OPEN_GROUPS:
        return node
    from omegaconf import OmegaConf

    structured = OmegaConf.structured(node)
    OmegaConf.set_struct(structured, False)
    return structured


def register_schema(group: str, name: str, node: type) -> None:
    """Register ``node`` as ``schema/<group>/<name>``: how a plugin adds a new option's schema (its YAML
    option then lists ``/schema/<group>/<name>@_here_`` first in its defaults)."""
    SCHEMAS.setdefault(group, {})[name] = node
    ConfigStore.instance().store(group=f"schema/{group}", name=name, node=_stored(group, node))


def register_all() -> None:
    cs = ConfigStore.instance()
    cs.store(name="config_schema", node=Config)
    for group, options in SCHEMAS.items():
        for name, node in options.items():
            cs.store(group=f"schema/{group}", name=name, node=_stored(group, node))


register_all()
