import itertools
import json
import re

import pytest
from hydra.errors import ConfigCompositionException

from failsafe_nav import ConfigError, load_config, make_env
from failsafe_nav.config import CONFIG_DIR
from tests.helpers import quiet_overrides

LOCALISER_CLASSES = {
    "ground_truth": "GroundTruthLocaliser",
    "dead_reckoning": "DeadReckoningLocaliser",
    "ekf_slam": "EKFSLAMLocaliser",
    "particle_filter": "ParticleFilterLocaliser",
    "particle_filter_paper": "ParticleFilterLocaliser",
}


MAP_CLASSES = {
    "scatter": "ScatterMap",
    "clusters": "ClustersMap",
    "perimeter": "PerimeterMap",
    "corridor": "CorridorMap",
    "mixed": "MixedMap",
    "route_mix": "MixedMap",
    "file": "FileMap",
    "strait": "StraitMap",
    "inlet": "InletMap",
    "islands": "IslandsMap",
}
REWARD_CLASSES = {
    "failsafe": "FailsafeReward",
    "baseline": "FailsafeReward",
    "belief": "BeliefReward",
    "belief_stop": "BeliefReward",
    "belief_route": "BeliefReward",
}


def class_name(node) -> str:
    return node._target_.rsplit(".", 1)[-1]


def expected_choice(cfg, group: str, option: str, reward_named: bool = False) -> None:
    """The composed ``cfg`` holds what ``group=option`` picks: its class, backend, or settings (an
    arm's reward gives way to a ``reward=`` named beside it, as any command-line choice does)."""
    if group == "map":
        assert class_name(cfg.map) == MAP_CLASSES[option]
    elif group == "localiser":
        assert class_name(cfg.localiser) == LOCALISER_CLASSES[option]
        if option.startswith("particle_filter"):
            assert cfg.localiser.proposal == ("fastslam1" if option.endswith("_paper") else "fastslam2")
    elif group == "reward":
        assert class_name(cfg.reward) == REWARD_CLASSES[option]
        if cfg.reward.terminate_on_lost or option == "baseline":  # arm=belief_stop switches the lost case off
            assert cfg.reward.penalise_lost == (option != "baseline")
    elif group == "logger":
        assert cfg.logger.backend == option
    elif group == "arm":
        belief = option.startswith("belief")
        if not reward_named:
            assert class_name(cfg.reward) == REWARD_CLASSES[option]
            assert cfg.reward.penalise_lost == cfg.reward.terminate_on_lost == (option in ("failsafe", "belief"))
        assert cfg.env.observe_uncertainty == belief
        assert cfg.reward.goal_confidence == (0.8 if option == "belief_route" else 0.5 if belief else 0.0)
        if option == "belief_stop":  # set in the arm's body: it holds whatever reward is named
            assert not cfg.reward.terminate_on_lost and not cfg.reward.penalise_lost
    elif group == "noise":
        scale = {"default": 1, "x3": 3, "x7": 7}[option]
        assert cfg.env.motion_noise.v_std == pytest.approx(0.05 * scale)
        assert cfg.env.motion_noise.w_std == pytest.approx(0.05 * scale)


def expected_observation_size(cfg) -> int:
    return 2 * cfg.env.n_bins + 2 + (2 if cfg.env.observe_uncertainty else 0)


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONFIG_DIR / group).glob("*.yaml"))


@pytest.fixture
def map_file(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("landmarks: [[0, 0], [3, 0], [0, 3], [4, 4]]\n")
    return path


def with_map_file(overrides: list[str], map_file) -> list[str]:
    return [*overrides, f"map.path={map_file}"] if "map=file" in overrides else overrides


@pytest.mark.parametrize("group", ["map", "localiser", "reward", "logger", "arm", "noise", "agent", "env", "train"])
def test_each_option_picks_its_class_and_the_env_has_the_observation_size_it_implies(group, map_file):
    for option in options(group):
        cfg = load_config(with_map_file([f"{group}={option}"], map_file))
        expected_choice(cfg, group, option)
        if group in ("localiser", "arm"):
            env = make_env(cfg, num_envs=2)
            td = env.reset()
            assert env.observation_spec["observation"].shape == (2, expected_observation_size(cfg))
            assert td["observation"].shape == (2, expected_observation_size(cfg))
            assert td["pose_estimate"].shape == (2, 3) and td["pose_covariance"].shape == (2, 3, 3)


def all_pairs(*groups: list[str]) -> list[tuple[str, ...]]:
    """Combinations with every pair of options from any two groups in at least one (a pairwise
    covering array, built greedily and deterministically): a fault between two groups' options
    shows in one of them, at a tenth of the full product's compositions (each ~0.3 s)."""

    def pairs(combo) -> set:
        return {
            (i, combo[i], j, combo[j])
            for i, j in itertools.combinations(range(len(combo)), 2)
            if combo[i] is not None and combo[j] is not None
        }

    uncovered = set().union(*(pairs(c) for c in itertools.product(*groups)))
    combos = []
    while uncovered:
        i, a, j, b = min(uncovered)
        combo = [None] * len(groups)
        combo[i], combo[j] = a, b
        for k, options in enumerate(groups):  # each free slot: the option that covers most new pairs
            if combo[k] is None:
                combo[k] = max(options, key=lambda o: len(pairs([*combo[:k], o, *combo[k + 1 :]]) & uncovered))
        combos.append(tuple(combo))
        uncovered -= pairs(combo)
    return combos


def test_all_pairs_covers_every_pair_in_fewer_combinations():
    groups = [["a", "b", "c"], ["x", "y"], ["1", "2", "3", "4"]]
    combos = all_pairs(*groups)
    for (i, gi), (j, gj) in itertools.combinations(enumerate(groups), 2):
        assert {(c[i], c[j]) for c in combos} == set(itertools.product(gi, gj))
    assert 12 <= len(combos) < 24


@pytest.mark.slow
@pytest.mark.parametrize("names", [("map", "localiser", "reward", "logger"), ("arm", "localiser", "reward", "noise")])
def test_every_pair_of_group_options_composes_with_its_classes(names, map_file):
    from failsafe_nav.transforms.binning import observation_size

    combos = all_pairs(*(options(g) for g in names))
    assert len(combos) >= max(len(options(a)) * len(options(b)) for a, b in itertools.combinations(names, 2))
    for combo in combos:
        cfg = load_config(with_map_file([f"{g}={o}" for g, o in zip(names, combo)], map_file))
        for group, option in zip(names, combo):
            expected_choice(cfg, group, option, reward_named=True)
        size = observation_size(cfg.env.n_bins, cfg.env.observe_uncertainty)
        assert size == expected_observation_size(cfg) == (76 if combo[0].startswith("belief") else 74)


def test_the_config_keys_users_rely_on_exist(cfg):
    keys = [
        "seed",
        "device",
        "env.num_envs",
        "env.dt",
        "env.max_steps",
        "env.sensor_range",
        "env.landmark_radius",
        "env.robot_radius",
        "env.motion_noise.v_std",
        "env.motion_noise.w_std",
        "env.sensor_noise.range_std",
        "env.sensor_noise.bearing_std",
        "env.linear_velocities",
        "env.angular_velocities",
        "reward.r_lost",
        "reward.r_collision",
        "reward.r_goal",
        "reward.distance_factor",
        "reward.goal_tolerance",
        "reward.min_landmarks",
        "reward.terminate_on_lost",
        "train.total_frames",
    ]
    from omegaconf import OmegaConf

    for key in keys:
        assert OmegaConf.select(cfg, key, throw_on_missing=True) is not None, key
    assert list(cfg.env.angular_velocities) == [-2.0, -1.0, 0.0, 1.0, 2.0]
    assert (cfg.reward.r_lost, cfg.reward.r_collision, cfg.reward.r_goal, cfg.reward.distance_factor) == (
        -300,
        -300,
        600,
        10,
    )
    assert load_config(["map=file", "map.path=x.yaml"]).map.path == "x.yaml"


@pytest.mark.parametrize(
    "override, key",
    [
        ("env.dt=0", "env.dt"),
        ("env.sensor_range=-1", "env.sensor_range"),
        ("env.n_bins=0", "env.n_bins"),
        ("env.angular_velocities=[]", "env.angular_velocities"),
        ("agent.gamma=1.5", "agent.gamma"),
        ("reward.goal_tolerance=0", "reward.goal_tolerance"),
        ("env.min_goal_distance=30", "env.min_goal_distance"),
        ("train.frames_per_batch=100", "train.frames_per_batch"),
        ("map=scatter map.min_landmarks=60", "map.min_landmarks"),
        ("reward.r_lost=nan", "reward.r_lost"),
        ("env.angular_velocities=[0.0,inf]", "env.angular_velocities"),
        ("eval.episodes=0", "eval.episodes"),
        ("recorder.episodes=-1", "recorder.episodes"),
        ("localiser=particle_filter localiser.proposal=fastslam3", "localiser.proposal"),
        ("localiser=particle_filter localiser.motion_noise_scale=-0.5", "localiser.motion_noise_scale"),
        ("localiser=ekf_slam localiser.association=closest", "localiser.association"),
        ("localiser=ekf_slam localiser.motion_noise_scale=-1", "localiser.motion_noise_scale"),
        ("localiser=dead_reckoning localiser.motion_noise_scale=-1", "localiser.motion_noise_scale"),
    ],
)
def test_bad_values_name_the_key(override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(override.split())


@pytest.mark.parametrize("override", ["env.dtt=0.1", "map=nowhere"])
def test_unknown_keys_and_options_fail(override):
    with pytest.raises(ConfigCompositionException):
        load_config([override])


@pytest.mark.parametrize(
    "override, key, cls",
    [
        ("reward.r_lots=1", "reward.r_lots", "FailsafeReward"),
        ("localiser=particle_filter localiser.num_particle=3", "localiser.num_particle", "ParticleFilterLocaliser"),
        ("map=scatter +map.sizee=3", "map.sizee", "ScatterMap"),
    ],
)
def test_a_misspelt_key_of_a_built_option_names_the_class_it_is_not_an_argument_of(override, key, cls):
    with pytest.raises(ConfigError, match=rf"^{re.escape(key)} is not an argument of \S+{cls} \(it takes .*\)") as err:
        load_config(override.split())
    assert "\n" not in str(err.value)


@pytest.mark.slow  # a training
@pytest.mark.parametrize("localiser", ["ground_truth", "particle_filter"])
def test_short_training_writes_checkpoint_log_and_summary(tmp_path, localiser):
    from failsafe_nav import load_policy
    from failsafe_nav.training.trainer import Trainer

    cfg = load_config(quiet_overrides(tmp_path, f"localiser={localiser}"))
    summary = Trainer(cfg, tmp_path).train()
    assert summary["train_frames"] == 2048 and summary["episodes"] == 8
    saved = json.loads((tmp_path / "metrics.json").read_text())
    rates = sum(saved[f"{k}_rate"] for k in ("success", "collision", "lost", "false_goal", "timeout"))
    assert abs(rates - 1.0) < 1e-6
    assert (tmp_path / "checkpoints" / "latest.pt").is_file() and (tmp_path / "checkpoints" / "best.pt").is_file()
    if localiser == "particle_filter":
        assert saved["position_error_rmse"] > 0
    loss_log = tmp_path / "logs" / "train" / "scalars" / "train" / "loss.csv"
    assert len(loss_log.read_text().splitlines()) >= 1
    env = make_env(cfg, num_envs=3)
    policy = load_policy(tmp_path, env=env)
    assert policy(env.reset())["action"].shape == (3,)


@pytest.mark.parametrize(
    "override, key",
    [
        ("reward.goal_confidence=1.0", "reward.goal_confidence"),
        ("reward=belief reward.goal_confidence=-0.5", "reward.goal_confidence"),
        ("reward=belief reward.max_position_std=-1", "reward.max_position_std"),
        ("env.uncertainty_scale=0", "env.uncertainty_scale"),
    ],
)
def test_bad_belief_values_name_the_key(override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(override.split())


@pytest.mark.slow
def test_a_single_run_of_a_study_is_the_job_its_sweep_fixes():
    """A group a study's sweep holds at one option (budget_study's arm=belief_route) is the study's
    default too: ``train +experiment=budget_study seed=1`` (no -m) trains the study's job, not the
    root's arm (it did: the baseline arm's reward, silently, under the study's name)."""
    from hydra import compose, initialize_config_dir

    from failsafe_nav.config import config_dir, register_all

    register_all()
    fixing = {}
    for experiment in sorted(p.stem for p in (CONFIG_DIR / "experiment").glob("*.yaml")):
        with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
            params = compose(
                config_name="config", overrides=[f"+experiment={experiment}"], return_hydra_config=True
            ).hydra.sweeper.params
        fixed = {k: str(v) for k, v in (params or {}).items() if "," not in str(v)}
        if not fixed:
            continue
        fixing[experiment] = fixed
        single = load_config([f"+experiment={experiment}"])
        assert single == load_config([f"+experiment={experiment}", *(f"{k}={v}" for k, v in fixed.items())]), fixed
        assert single.reward._target_.endswith("BeliefReward") and single.reward.uncertainty_factor == 300.0
    assert {"budget_study", "teacher_study", "safety_levers", "map_observation_study"} <= set(fixing)
    assert all(fixed["arm"] == "belief_route" for fixed in fixing.values())


@pytest.mark.slow
@pytest.mark.parametrize("experiment, jobs", [("failsafe_study", 45), ("failsafe_study_paper_filter", 20)])
def test_the_failsafe_study_composes_every_job(experiment, jobs):
    from hydra import compose, initialize_config_dir

    from failsafe_nav.config import config_dir
    from failsafe_nav.transforms import BeliefReward, FailsafeReward

    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        params = compose(
            config_name="config", overrides=[f"+experiment={experiment}"], return_hydra_config=True
        ).hydra.sweeper.params
    grid = list(itertools.product(*(str(v).split(",") for v in params.values())))
    assert len(grid) == jobs
    localiser = "EKFSLAMLocaliser" if experiment == "failsafe_study" else "ParticleFilterLocaliser"
    noise = {"default": 0.05, "x3": 0.15, "x7": 0.35}
    built = set()
    for combo in grid:
        chosen = dict(zip(params.keys(), combo))
        cfg = load_config([f"+experiment={experiment}", *(f"{k}={v}" for k, v in chosen.items())])
        assert cfg.seed == int(chosen["seed"]) and set(cfg.eval.maps) == {"crossing", "bay"}
        if (chosen["noise"], chosen["arm"]) in built:
            continue  # seeds differ only in the seed: one env per arm and noise level
        built.add((chosen["noise"], chosen["arm"]))
        env = make_env(cfg, num_envs=2)
        localiser_module, reward_module = env.transform[0], env.transform[4]
        assert type(localiser_module).__name__ == localiser
        assert localiser_module.v_std == pytest.approx(
            noise[chosen["noise"]]
        )  # the filter assumes the simulator's noise
        assert env.base_env.v_std == pytest.approx(noise[chosen["noise"]])
        belief = chosen["arm"] == "belief"
        assert isinstance(reward_module, BeliefReward) == belief and isinstance(reward_module, FailsafeReward)
        assert reward_module.penalise_lost == (chosen["arm"] != "baseline")
        assert reward_module.goal_confidence == (0.5 if belief else 0.0)
        assert env.observation_spec["observation"].shape[-1] == (76 if belief else 74)


def test_extra_evaluations_false_skips_the_studys_maps_and_localisers(tmp_path):
    from failsafe_nav.reporting.run_folder import evaluate_under

    cfg = load_config(["+experiment=route_study", "eval.extra_evaluations=false"])
    assert len(cfg.eval.maps) == 6 and list(cfg.eval.under) == ["ground_truth"]  # still composed
    assert evaluate_under(cfg, None, tmp_path) == {} and not any(tmp_path.iterdir())  # never rolled out


@pytest.mark.parametrize(
    "lever, key, value",
    [
        ("collision_x3", "reward.r_collision", -1000.0),
        ("clearance", "reward.clearance_cost", 10.0),
        ("one_step", "agent.n_steps", 1),
        ("single_dqn", "agent.double_dqn", False),
    ],
)
def test_each_safety_lever_changes_its_one_setting_and_the_lever_study_sweeps_them_all(lever, key, value):
    from hydra import compose, initialize_config_dir

    from failsafe_nav.config import config_dir

    plain, levered = load_config([]), load_config([f"lever={lever}"])
    section, name = key.split(".")
    assert levered[section][name] == value and plain[section][name] != value
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        params = compose(
            config_name="config", overrides=["+experiment=safety_levers"], return_hydra_config=True
        ).hydra.sweeper.params
    assert lever in str(params.lever).split(",")


@pytest.mark.parametrize(
    "old, new",
    [
        ("train.eval_every_frames", "train.validation_every_frames"),
        ("train.eval_episodes", "train.validation_episodes"),
        ("train.eval_seed", "train.validation_seed"),
    ],
)
def test_renamed_keys_fail_with_the_new_name(old, new):
    with pytest.raises(ConfigError, match=rf"^{old} was renamed {new}: use {new}=\.\.\.$"):
        load_config([f"{old}=5"])
    assert load_config([f"{new}=5"]).train[new.split(".")[1]] == 5


@pytest.mark.slow
def test_the_route_study_composes_every_job_and_its_planner_rows():
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    from failsafe_nav.agents.planner import CoastalPlanner
    from failsafe_nav.config import config_dir
    from failsafe_nav.transforms import BeliefReward, FailsafeReward

    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        params = compose(
            config_name="config", overrides=["+experiment=route_study"], return_hydra_config=True
        ).hydra.sweeper.params
    grid = list(itertools.product(*(str(v).split(",") for v in params.values())))
    assert len(grid) == 30
    families = {"default_maps", "strait", "inlet", "islands_heldout", "crossing", "bay"}
    built = set()
    for combo in grid:
        chosen = dict(zip(params.keys(), combo))
        cfg = load_config(["+experiment=route_study", *(f"{k}={v}" for k, v in chosen.items())])
        assert cfg.seed == int(chosen["seed"]) and set(cfg.eval.maps) == families
        assert set(cfg.map.components) == {"scatter", "clusters", "perimeter", "corridor", "strait", "inlet"}
        assert set(cfg.eval.under) == {"ground_truth"} and cfg.eval.episodes == 200
        if (chosen["noise"], chosen["arm"]) in built:
            continue
        built.add((chosen["noise"], chosen["arm"]))
        env = make_env(cfg, num_envs=2)
        reward = env.transform[4]
        assert type(env.transform[0]).__name__ == "EKFSLAMLocaliser"
        assert env.base_env.v_std == pytest.approx({"default": 0.05, "x3": 0.15}[chosen["noise"]])
        assert isinstance(reward, FailsafeReward) and not reward.terminate_on_lost
        assert isinstance(reward, BeliefReward) == (chosen["arm"] != "baseline")
        assert reward.uncertainty_factor == (300.0 if chosen["arm"] == "belief_route" else 0.0)
    for agent in ("coastal_planner", "shortest_planner"):
        cfg = load_config(["+experiment=route_study", f"agent={agent}", "arm=belief_stop"])
        planner = instantiate(cfg.agent)
        assert isinstance(planner, CoastalPlanner) and planner.blind_cost == (1.0 if agent == "coastal_planner" else 0)
