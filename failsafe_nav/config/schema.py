"""The root sections' schemas (env, train, eval, logger, recorder) and the registration of every
option's schema in Hydra's ConfigStore. A component's schema is generated from its class
(:func:`failsafe_nav.arguments.schema_of`); its option's YAML names the class (``_target_``), sets what
differs from the signature (``dt: ${env.dt}``) and lists ``/schema/<group>/<name>@_here_`` first in its
defaults. The schemas live in ``schema/`` groups, so they are never offered as options.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

from failsafe_nav.arguments import (
    at_least,
    each_in_unit_interval_open,
    each_positive,
    each_probability_positive,
    file_name,
    non_empty,
    non_negative,
    one_of,
    positive,
    schema_of,
    unit_interval_open,
)
from failsafe_nav.config.schema_cache import shipped_schemas


@dataclass
class MotionNoiseConfig:
    v_std: Annotated[float, non_negative()] = 0.05  # m/s, executed linear velocity noise
    w_std: Annotated[float, non_negative()] = 0.05  # rad/s, executed angular velocity noise


@dataclass
class SensorNoiseConfig:
    range_std: Annotated[float, non_negative()] = 0.05  # m
    bearing_std: Annotated[float, non_negative()] = 0.02  # rad


@dataclass
class WorldConfig:
    """How the simulated world departs from the filters' model (config group ``world``)."""

    integration: Annotated[str, one_of("exact", "euler")] = "exact"  # exact: the arc the filters assume
    speed_bias_std: Annotated[float, non_negative()] = 0.0  # relative bias of executed v and w, drawn per episode
    outlier_rate: Annotated[float, unit_interval_open()] = 0.0  # share of visible readings replaced by false returns


@dataclass
class EnvConfig:
    # 128 envs step the localiser's batched maths 1.7x faster per frame than 32 (docs/performance.md)
    num_envs: Annotated[int, at_least(1)] = 128
    dt: Annotated[float, positive()] = 0.25  # s
    max_steps: Annotated[int, at_least(1)] = 200
    sensor_range: Annotated[float, positive()] = 5.0  # m
    landmark_radius: Annotated[float, non_negative()] = 1.0  # m
    robot_radius: Annotated[float, non_negative()] = 0.0  # m
    motion_noise: MotionNoiseConfig = field(default_factory=MotionNoiseConfig)
    sensor_noise: SensorNoiseConfig = field(default_factory=SensorNoiseConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    linear_velocities: Annotated[list[float], non_empty()] = field(default_factory=lambda: [1.0])  # m/s
    angular_velocities: Annotated[list[float], non_empty()] = field(
        default_factory=lambda: [-2.0, -1.0, 0.0, 1.0, 2.0]
    )  # rad/s
    n_bins: Annotated[int, at_least(1)] = 36
    normalise_observation: bool = True
    goal_distance_scale: Annotated[float, positive()] = 10.0  # m
    start_clearance: Annotated[float, non_negative()] = 2.0  # m from any landmark centre
    min_goal_distance: Annotated[float, non_negative()] = 5.0  # m
    max_goal_distance: Annotated[float, positive()] = 12.0  # m
    endpoint_visibility_margin: Annotated[float, non_negative()] = 1.0  # m inside the sensor range
    # append the belief's position std / uncertainty_scale (clipped to [0, 1]) and the ESS fraction
    observe_uncertainty: bool = False
    # m: 1 m, twice the goal tolerance, is where a belief can no longer tell arrival from a miss, so
    # the clip loses nothing a policy could use; the filters' spreads here (0.02-0.3 m) stay well inside
    uncertainty_scale: Annotated[float, positive()] = 1.0
    # append the localiser's own map beyond sensor_range, binned like the scan (3 x n_bins entries:
    # nearest distance / map_range, count, smallest spread / uncertainty_scale); what the
    # information-fair planner plans on (transforms/mapped_landmarks.py). Needs a localiser with a map
    observe_map: bool = False
    map_range: Annotated[float, positive()] = 20.0  # m: mapped distances are divided by it, clipped to 1


@dataclass
class TrainConfig:
    total_frames: Annotated[int, at_least(1)] = 1000000
    frames_per_batch: Annotated[int, at_least(1)] = 1024  # env.num_envs x 8 steps
    validation_every_frames: Annotated[int, at_least(0)] = 125000  # 0: only at the end
    validation_episodes: Annotated[int, at_least(1)] = 200  # periodic evaluation and the choice of best.pt
    validation_seed: Annotated[int, at_least(0)] = 12345  # those episodes (eval.seed: the held-out ones)
    keep_best: bool = True  # report (and load by default) the weights with the best validation success
    # which validation success ranks checkpoints: the training map's as a whole (mix), or, on a mixed
    # map, each family's with its own validation_episodes, the worst (worst_family) or their mean
    select_by: Annotated[str, one_of("mix", "worst_family", "mean_family")] = "mix"
    # a budget study in one run: at each of these frames the weights kept so far (best.pt's, with
    # keep_best) get the held-out evaluation, written to budgets/<frames>/, as a run that stopped there
    evaluate_at_frames: Annotated[list[int], each_positive()] = field(default_factory=list)
    checkpoint_every_frames: Annotated[int, at_least(0)] = 250000
    auto_resume: bool = True  # an output dir holding this run's latest.pt (requeued job) continues it
    log_every_batches: Annotated[int, at_least(1)] = 10
    progress_bar: bool = True
    # the link under ./outputs/ a finished single run updates (outputs/latest); a name of your own keeps
    # your main job's link (train.latest_link=main_job), null leaves every link alone (a smoke run)
    latest_link: Annotated[str | None, file_name()] = "latest"
    # torch threads; 0 keeps torch's default. Two: the learner's matrix products on both cores of a
    # 2-core machine (1.3x); parallel sweep jobs on a small machine want 1 each
    num_threads: Annotated[int, at_least(0)] = 2
    # TorchRL's collector options for a GPU: torch.compile the exploring policy, capture it in a
    # CUDA graph (a CUDA device only), leave out the collector's CUDA synchronisations
    compile_policy: bool = False
    cudagraph_policy: bool = False
    no_cuda_sync: bool = False


@dataclass
class EvalConfig:
    """The held-out evaluation: at the end of training and in ``failsafe_nav.evaluate``."""

    episodes: Annotated[int, at_least(1)] = 100
    seed: Annotated[int, at_least(0)] = 54321  # held-out episodes, distinct from train.validation_seed
    trace_episodes: Annotated[int, at_least(0)] = 5  # first episodes kept step by step (trajectories.npz)
    # every stop rule scored from one rollout with the arrival test off (evaluation/stop_rules.py): the
    # paper's plain rule and the exact test at each confidence; [] turns the scoring off
    stop_confidences: Annotated[list[float], each_in_unit_interval_open()] = field(
        default_factory=lambda: [0.3, 0.5, 0.7, 0.8, 0.9, 0.95]
    )
    # success is reported at each of these false-goal rates, the confidence chosen on the validation episodes
    false_goal_budgets: Annotated[list[float], each_probability_positive()] = field(default_factory=lambda: [0.05, 0.1])
    # those validation episodes (eval.episodes of them): a seed other than eval.seed (eval/default.yaml:
    # train.validation_seed's)
    stop_validation_seed: Annotated[int, at_least(0)] = 12345
    # references on the same held-out episodes (reporting/references.py): the same policy with the
    # true pose, and the planners named here (agent options that need no training, e.g.
    # [coastal_planner, seen_map_planner]), each with the paired difference in success
    true_pose_reference: bool = True
    references: list[str] = field(default_factory=list)
    # extra localisers to evaluate the final policy under, name -> localiser config; fill it with
    # a defaults entry such as ``/localiser@eval.under.particle_filter: particle_filter``
    under: dict[str, Any] = field(default_factory=dict)
    # extra maps to evaluate the final policy on (with the run's localiser), name -> map config;
    # e.g. ``/map@eval.maps.crossing: file`` and ``eval.maps.crossing.path``
    maps: dict[str, Any] = field(default_factory=dict)
    # false: the held-out evaluation alone, without eval.under and eval.maps (which a composed study
    # fills; Hydra merges ``eval.maps={}`` into them rather than emptying them)
    extra_evaluations: bool = True


@dataclass
class RecorderConfig:
    """Rerun recordings of the first evaluation episodes (``recordings/*.rrd``)."""

    backend: Annotated[str, one_of("rerun", "none")] = "rerun"
    episodes: Annotated[int, at_least(0)] = 5
    particles: bool = True  # log the particle cloud each step
    rays: bool = True  # log a ray to every visible landmark each step


@dataclass
class LoggerConfig:
    backend: Annotated[str, one_of("csv", "tensorboard", "wandb", "none")] = "csv"
    project: str = "failsafe_nav"


@dataclass
class Config:
    seed: Annotated[int, at_least(0)] = 0
    device: Annotated[str, one_of("auto", "cpu", "cuda")] = "auto"
    env: EnvConfig = field(default_factory=EnvConfig)
    map: Any = None
    localiser: Any = None
    reward: Any = None  # typed by its option's schema, or by its class's (validate.apply_class_schemas)
    agent: Any = None  # typed by its option's schema (dqn, ppo), or by its class's; oracle planners evaluate only
    teacher: Any = None  # a privileged policy that labels the student's states while training (DAgger); null: none
    train: TrainConfig = field(default_factory=TrainConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    recorder: RecorderConfig = field(default_factory=RecorderConfig)
    checkpoint: str | None = None  # failsafe_nav.evaluate: a run dir or a checkpoint file
    resume: str | None = None  # failsafe_nav.train: a run dir to continue in place


# groups built from a class: their options' schemas come from the classes, and their nodes accept keys
# beyond the schema so that an option inheriting a project option (``defaults: [failsafe]``) can add its
# own class's arguments; every key is then typed and checked by the class's schema at start-up
# (validate.apply_class_schemas)
COMPONENT_GROUPS = ("map", "localiser", "reward", "agent", "teacher")


def register_schema(group: str, name: str, component: type) -> None:
    """Register ``schema/<group>/<name>``, the schema of ``component`` (a class, or a config dataclass):
    how a plugin adds a new option's schema (its YAML option then lists ``/schema/<group>/<name>@_here_``
    first in its defaults). An option without a schema entry is typed by its class at start-up anyway."""
    schema = component if dataclasses.is_dataclass(component) else schema_of(component)
    node = OmegaConf.structured(schema)
    OmegaConf.set_struct(node, False)  # open to new keys (see COMPONENT_GROUPS)
    ConfigStore.instance().store(group=f"schema/{group}", name=name, node=node)


def shipped_options(conf_dir: Path):
    """(group, name, class path) of every shipped option that lists its own schema entry and names its
    class (``_target_``, or ``<group>._target_`` in a ``@package _global_`` option)."""
    for group in COMPONENT_GROUPS:
        for path in sorted((conf_dir / group).glob("*.yaml")):
            option = OmegaConf.load(path)
            target = option.get("_target_") or (option.get(group) or {}).get("_target_")
            if target and any(str(d).startswith(f"/schema/{group}/{path.stem}@") for d in option.get("defaults", [])):
                yield group, path.stem, target


@functools.cache
def register_all() -> None:
    """Store the root schema and every shipped option's schema (once; before any compose). Lazy, not at
    import: where the schema cache (config/schema_cache.py) is cold it imports the component classes."""
    # the root schema, first in config.yaml's defaults, types the root sections (env, train, eval, logger,
    # recorder) for every option of their groups, a user's own included
    ConfigStore.instance().store(name="config_schema", node=Config)
    options = shipped_options(Path(__file__).resolve().parents[1] / "conf")
    for group, name, schema in shipped_schemas(options):  # read from the cache: no class imported
        register_schema(group, name, schema)
