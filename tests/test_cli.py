"""What a user sees when a command goes wrong: one message naming the problem, no traceback."""

import pytest

from tests.helpers import run_main

pytestmark = pytest.mark.slow  # many composed configs: the slow tier


@pytest.mark.parametrize(
    "override, expected",
    [
        ("env.dt=-0.5", "config error: env.dt=-0.5 is not allowed: expected a number > 0"),
        (
            "localiser=particle_filter localiser.num_particles=0",
            "config error: localiser.num_particles=0 is not allowed: expected an integer >= 1",
        ),
        ("env.dtt=0.1", "config error: Could not override 'env.dtt': Key 'dtt' not in 'EnvConfig'"),
        (
            "localiser=kalman",
            "config error: In 'config': Could not find 'localiser/kalman' (options in 'localiser': dead_reckoning,",
        ),
        (
            "reward.goal_confidence=abc",
            "config error: reward.goal_confidence=abc: Value 'abc' of type 'str' could not be converted to Float",
        ),
        ("map.path=bay", "config error: map.path needs map=file (failsafe_nav.sim.maps.MixedMap generates maps"),
        ("map=file", "config error: map.path is empty: map=file needs map.path="),
        ("map=file map.path=/no/such/map.yaml", "map file error: map file /no/such/map.yaml does not exist"),
        ("hydra.run.dir=/dev/null/run", "config error: output dir /dev/null/run is not writable"),
        ("hydra.run.dir=/proc/run", "config error: output dir /proc/run is not writable (/proc: permission denied)"),
        ("resume=/no/such/run", "checkpoint error: resume=/no/such/run: checkpoint /no/such/run does not exist"),
        ("~seed", "config error: ~seed deletes a key every run needs: set seed=... instead"),
        (
            "checkpoint=runs/seed=0,arm=x",  # a sweep job's dir, unquoted
            "config error: override 'checkpoint=runs/seed=0,arm=x' is not Hydra override syntax: mismatched input '=' "
            "expecting <EOF> (a value holding = or , is quoted: checkpoint=\"'runs/seed=0,arm=x'\" in the shell)",
        ),
        ("teacher=null", "config error: teacher=null: the teacher group takes an option's name (options: "),
        # found by the override fuzz (tests/test_override_fuzz.py): tracebacks before
        ("env=-1", "config error: env=-1: the env group takes an option's name (options: default)"),
        (
            "map.components.scatter=-1",
            "config error: map.components.scatter=-1: a component is a map option's config (with _target_)",
        ),
        ("map.weights.scatter=-1", "config error: map.weights must be >= 0 with a positive sum"),
        (
            "map.components.perimeter._target_=99999999999",
            "config error: map.components.perimeter._target_='99999999999' cannot be imported",
        ),
        (
            "map.components.scatter.max_landmarks=99999999999",
            # the simulator's slots (3 copies x 232 envs x 1e11 slots x 32 B) and an evaluation rollout's
            # visibility bytes (200 episodes x 200 steps x 1e11 slots), refused before any allocation
            "config error: this configuration needs about 7148800.6 GB of memory",
        ),
        (
            "recorder=none ~recorder",
            "config error: ~recorder deletes a key every run needs: recorder=none turns it off",
        ),
        ("hydra/launcher=nope", "config error: In 'hydra/config': Could not find 'hydra/launcher/nope'"),
        (
            "eval.references=[coastal_planner,nope]",
            "config error: eval.references: no agent option 'nope' (the shipped ones: belief_planner, coastal_planner,",
        ),
        (
            "eval.references=[ppo]",
            "config error: eval.references: agent=ppo is a learning agent, not a reference: name planners that need "
            "no training (belief_planner, coastal_planner, seen_map_planner, shortest_planner)",
        ),
        (
            "eval.stop_confidences=[0.5,1.0]",
            "config error: eval.stop_confidences=[0.5, 1.0] is not allowed: expected a list of numbers in [0, 1)",
        ),
    ],
)
def test_bad_input_fails_fast_with_one_clear_message(tmp_path, override, expected):
    args = override.split()
    if not override.startswith("hydra.run.dir"):
        args.append(f"hydra.run.dir={tmp_path / 'run'}")
    result = run_main("failsafe_nav.train", *args)
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith(expected) and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "run").exists()  # a failed start leaves no dir behind


USER_CONF = {"agent/quiet_dqn.yaml": "defaults:\n  - dqn\n  - _self_\nname: quiet_dqn\nhidden_sizes: [16]\n"}


@pytest.fixture
def user_conf(tmp_path):
    for name, text in USER_CONF.items():
        (tmp_path / "conf" / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "conf" / name).write_text(text)
    return tmp_path / "conf"


@pytest.mark.parametrize("module", ["failsafe_nav.train", "failsafe_nav.evaluate"])
@pytest.mark.parametrize(
    "flags, expected",
    [
        (["--cfg", "job"], "eval:\n"),
        (["-c", "job"], "eval:\n"),
        (["--cfg=job"], "eval:\n"),
        (["--cfg", "job", "--package", "eval"], "# @package eval\nepisodes:"),
        (["--info", "defaults"], "Defaults List"),
        (["--help"], "Config groups"),
        (["--hydra-help"], "Hydra (1.3"),
        (["agent=quiet_dqn", "-cd", "{user_conf}", "--cfg", "job"], "name: quiet_dqn"),
        (["agent=quiet_dqn", "--config-dir", "{user_conf}", "-c", "job"], "name: quiet_dqn"),
    ],
)
def test_every_hydra_flag_works_in_both_forms(tmp_path, user_conf, module, flags, expected):
    flags = [f.format(user_conf=user_conf) for f in flags]
    # overrides before the flags, as Hydra's parser wants; --hydra-help composes no app config
    overrides = [] if "--hydra-help" in flags else ["seed=3"]
    done = run_main(module, *overrides, *flags, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert expected in done.stdout
    assert not (tmp_path / "outputs").exists()  # nothing ran


@pytest.mark.parametrize("module", ["failsafe_nav.train", "failsafe_nav.evaluate"])
@pytest.mark.parametrize(
    "args, message",
    [
        (["seed=1", "--cfg"], "config error: argument --cfg/-c: expected one argument (see --help)"),
        (["-cd"], "config error: argument --config-dir/-cd: expected one argument (see --help)"),
        (["seed=-1"], "config error: seed=-1 is not allowed: expected an integer >= 0"),
        (["+train.foo=1"], "config error: train.foo is not a key of train (it has total_frames,"),
    ],
)
def test_a_flag_without_its_value_or_a_bad_root_key_fails_in_one_line(tmp_path, module, args, message):
    done = run_main(module, *args, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().startswith(message) and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert not (tmp_path / "outputs").exists()


def test_a_missing_launcher_names_the_extra_that_installs_it(tmp_path):
    result = run_main("failsafe_nav.train", "hydra/launcher=nope", f"hydra.run.dir={tmp_path / 'run'}")
    assert result.returncode == 2
    assert result.stderr.strip().endswith("(the submitit launchers: pip install 'failsafe-nav[launchers]')")


@pytest.mark.parametrize(
    "override, expected",
    [
        # found by the override fuzz: a nested component's checks, and a nested node that is no component
        ("agent.predictor.dt=0", "config error: agent.predictor.dt=0.0 is not allowed: expected a number > 0"),
        ("agent.predictor=abc", "config error: agent.predictor must be an EKF-SLAM localiser's config"),
    ],
)
def test_a_planners_nested_predictor_is_checked_in_one_line(tmp_path, override, expected):
    args = ["agent=belief_planner", "localiser=ekf_slam", "eval.episodes=2", override, f"hydra.run.dir={tmp_path}"]
    result = run_main("failsafe_nav.evaluate", *args)
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith(expected) and len(result.stderr.strip().splitlines()) == 1, result.stderr


@pytest.mark.parametrize(
    ("launcher", "cpus", "threads"),
    [
        ({"_target_": "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher", "n_jobs": -1}, 2, 1),
        ({"_target_": "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher", "n_jobs": 2}, 8, 4),
        ({"_target_": "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher", "n_jobs": 16}, 8, 1),
        ({"_target_": "hydra._internal.core_plugins.basic_launcher.BasicLauncher"}, 2, None),
    ],
)
def test_a_joblib_sweep_shares_the_cpus_among_its_parallel_jobs(launcher, cpus, threads):
    from omegaconf import OmegaConf

    from failsafe_nav.config.cli import threads_per_parallel_job

    assert threads_per_parallel_job(OmegaConf.create(launcher), cpus=cpus) == threads
