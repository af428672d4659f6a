"""The package as a user gets it: configs shipped inside it, console scripts, options of a user's own
package on Hydra's search path, ``--help``, map files by name, and no husks from failed runs."""

import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from hydra.errors import ConfigCompositionException

from failsafe_nav import ConfigError, load_config, make_env
from failsafe_nav.sim.maps.file import FileMap, MapFileError, resolve_map_path
from tests.helpers import quiet_overrides, run_cli, run_main

REPO = Path(__file__).resolve().parents[1]

USER_PACKAGE = {
    "deepstop_nav/__init__.py": '''
        from failsafe_nav.localisation import ParticleFilterLocaliser
        from failsafe_nav.transforms import FailsafeReward


        class DeepStopReward(FailsafeReward):
            """A reward of the user's own with an argument no schema of failsafe-nav knows."""

            def __init__(self, stop_tolerance: float = 0.25, marker: str = "", **kwargs):
                super().__init__(**kwargs)
                self.stop_tolerance = stop_tolerance
                if marker:
                    open(marker, "w").write(f"{type(self).__name__} stop_tolerance={stop_tolerance}")


        class LabelledFilter(ParticleFilterLocaliser):
            def __init__(self, label: str = "", **kwargs):
                super().__init__(**kwargs)
                self.label = label


        class BrokenReward(FailsafeReward):
            def __init__(self, **kwargs):
                raise RuntimeError("deliberately broken")
    ''',
    "my_conf/reward/deepstop.yaml": """
        _target_: deepstop_nav.DeepStopReward
        stop_tolerance: 0.3
        goal_tolerance: 0.4
        marker: ""
    """,
    "my_conf/reward/broken.yaml": "_target_: deepstop_nav.BrokenReward\n",
    # inherits a project option and adds its own class's argument
    "my_conf/reward/deepstop_failsafe.yaml": """
        defaults:
          - failsafe
          - _self_
        _target_: deepstop_nav.DeepStopReward
        stop_tolerance: 0.35
    """,
    "my_conf/localiser/labelled.yaml": """
        _target_: deepstop_nav.LabelledFilter
        num_particles: 7
        label: seven
    """,
    "my_conf/map/ring.yaml": """
        defaults:
          - file
          - _self_
        path: pkg://deepstop_nav/ring.yaml
    """,
    "deepstop_nav/ring.yaml": "landmarks: [[0, 0], [4, 0], [8, 0], [8, 4], [8, 8], [4, 8], [0, 8], [0, 4]]\n",
    # the same option shipped inside the user's package, for hydra.searchpath=[pkg://deepstop_nav.conf]
    "deepstop_nav/conf/__init__.py": "",
    "deepstop_nav/conf/reward/deepstop.yaml": "_target_: deepstop_nav.DeepStopReward\nstop_tolerance: 0.2\n",
}


@pytest.fixture
def user_package(tmp_path, monkeypatch):
    """A user's package and config dir in a temporary directory, importable, outside this repo."""
    root = tmp_path / "user"
    for relative, text in USER_PACKAGE.items():
        path = root / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text).lstrip())
    monkeypatch.syspath_prepend(str(root))
    monkeypatch.setenv("PYTHONPATH", str(root))
    return root


def test_a_users_classes_with_arguments_of_their_own_compose_and_keep_the_range_checks(user_package):
    conf = user_package / "my_conf"
    cfg = load_config(["reward=deepstop", "localiser=labelled", "map=ring"], config_dirs=[conf])
    assert (cfg.reward.stop_tolerance, cfg.reward.goal_tolerance, cfg.reward.min_landmarks) == (0.3, 0.4, 2)
    assert (cfg.localiser.num_particles, cfg.localiser.label, cfg.localiser.resampling) == (7, "seven", "systematic")
    env = make_env(cfg, num_envs=2)
    names = [type(t).__name__ for t in env.transform]
    assert names[0] == "LabelledFilter" and "DeepStopReward" in names
    assert env.reset()["observation"].shape == (2, 74)
    reward = next(t for t in env.transform if type(t).__name__ == "DeepStopReward")
    assert (reward.stop_tolerance, reward.goal_tolerance) == (0.3, 0.4)
    with pytest.raises(ConfigError, match=r"reward.goal_tolerance=-1.0 is not allowed: expected a number > 0"):
        load_config(["reward=deepstop", "reward.goal_tolerance=-1"], config_dirs=[conf])
    with pytest.raises(ConfigError, match=r"localiser.num_particles: Value 'many'"):
        load_config(["localiser=labelled", "localiser.num_particles=many"], config_dirs=[conf])
    # the same options through Hydra's own search-path key
    cfg = load_config(["reward=deepstop", f"hydra.searchpath=[file://{conf}]"])
    assert cfg.reward.stop_tolerance == 0.3
    cfg = load_config(["reward=deepstop"], config_dirs=["pkg://deepstop_nav.conf"])
    assert (cfg.reward.stop_tolerance, cfg.reward.goal_tolerance) == (0.2, 0.5)


def test_an_option_inheriting_a_project_option_adds_its_own_class_arguments(user_package):
    conf = user_package / "my_conf"
    cfg = load_config(["reward=deepstop_failsafe"], config_dirs=[conf])
    assert (cfg.reward.stop_tolerance, cfg.reward.r_lost, cfg.reward.goal_tolerance) == (0.35, -300.0, 0.5)
    reward = next(t for t in make_env(cfg, num_envs=1).transform if type(t).__name__ == "DeepStopReward")
    assert reward.stop_tolerance == 0.35
    with pytest.raises(ConfigError, match=r"^reward.stop_tolerence is not an argument of deepstop_nav.DeepStopReward"):
        load_config(["reward=deepstop_failsafe", "+reward.stop_tolerence=0.1"], config_dirs=[conf])
    with pytest.raises(ConfigError, match=r"reward.goal_tolerance=0.0 is not allowed"):  # the project's checks stay
        load_config(["reward=deepstop_failsafe", "reward.goal_tolerance=0"], config_dirs=[conf])


def test_a_user_reward_must_derive_from_the_projects_and_a_missing_class_is_named(user_package, tmp_path):
    conf = tmp_path / "conf2"
    (conf / "reward").mkdir(parents=True)
    (conf / "reward" / "alien.yaml").write_text("_target_: collections.OrderedDict\n")
    (conf / "reward" / "missing.yaml").write_text("_target_: no_such_module.Reward\n")
    with pytest.raises(
        ConfigError, match="reward._target_='collections.OrderedDict' is not a subclass of .*FailsafeReward"
    ):
        load_config(["reward=alien"], config_dirs=[conf])
    with pytest.raises(ConfigError, match="reward._target_='no_such_module.Reward' cannot be imported"):
        load_config(["reward=missing"], config_dirs=[conf])
    with pytest.raises(ConfigError, match="config dir .*nowhere does not exist"):
        load_config([], config_dirs=[tmp_path / "nowhere"])


@pytest.mark.slow
def test_a_user_package_trains_through_the_search_path_without_touching_this_repo(user_package, tmp_path):
    marker = tmp_path / "built.txt"
    run_dir = tmp_path / "run"
    result = run_cli(
        "failsafe_nav.train",
        *quiet_overrides(tmp_path),
        "reward=deepstop",
        "localiser=labelled",
        "map=ring",
        "env.min_goal_distance=3",
        "env.max_goal_distance=8",
        f"reward.marker={marker}",
        f"hydra.searchpath=[file://{user_package / 'my_conf'}]",
        f"hydra.run.dir={run_dir}",
        "recorder=none",
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert marker.read_text() == "DeepStopReward stop_tolerance=0.3"
    assert (run_dir / "checkpoints" / "latest.pt").is_file() and (run_dir / "metrics.json").is_file()
    assert "stop_tolerance: 0.3" in (run_dir / ".hydra" / "config.yaml").read_text()
    # evaluate and resume find the user's map, localiser and reward through the run's own search path
    marker.unlink()
    evaluated = run_cli(
        "failsafe_nav.evaluate", f"checkpoint={run_dir}", "eval.episodes=4", "recorder=none",
        f"hydra.run.dir={tmp_path / 'eval'}", cwd=tmp_path,
    )  # fmt: skip
    assert evaluated.returncode == 0, evaluated.stderr[-2000:]
    assert marker.read_text() == "DeepStopReward stop_tolerance=0.3"
    assert "LabelledFilter" in (tmp_path / "eval" / "metrics.json").read_text()
    resumed = run_cli(
        "failsafe_nav.train", f"resume={run_dir}", "train.total_frames=2560", f"hydra.run.dir={tmp_path / 'again'}",
        cwd=tmp_path,
    )  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert "continuing from frame 2048" in resumed.stdout


def test_schema_entries_are_not_options():
    with pytest.raises(ConfigCompositionException):
        load_config(["localiser=particle_filter_schema"])
    with pytest.raises(ConfigCompositionException, match="schema"):
        load_config(["+schema/localiser=particle_filter"])


@pytest.mark.slow
def test_help_lists_every_group_with_its_options_and_the_main_keys():
    result = run_main("failsafe_nav.train", "--help")
    assert result.returncode == 0
    text = result.stdout
    assert text.startswith("failsafe-nav-train (python -m failsafe_nav.train)")
    groups = dict(re.findall(r"^  ([\w/]+): (.+)$", text, flags=re.M))  # Hydra's own "group: options" lines
    assert groups["localiser"] == "dead_reckoning, ekf_slam, ground_truth, particle_filter, particle_filter_paper"
    assert groups["reward"] == "baseline, belief, failsafe"
    assert set(groups) >= {"env", "map", "agent", "train", "logger", "eval", "recorder", "noise", "arm", "experiment"}
    assert not set(groups) & {"schema", "hydra"} and "_schema" not in text and "schema/" not in text
    assert "train.total_frames=1000000" in text and "env.num_envs=128" in text
    assert "train.total_frames=5000" in run_main("failsafe_nav.train", "train.total_frames=5000", "--help").stdout
    evaluate = run_main("failsafe_nav.evaluate", "--help").stdout
    assert evaluate.startswith("failsafe-nav-evaluate") and "checkpoint=RUN_DIR_OR_FILE" in evaluate


def test_map_path_names_a_file_a_package_file_or_a_shipped_example(tmp_path):
    shipped = resolve_map_path("bay")
    assert shipped.is_file() and shipped.parent.name == "maps"
    assert resolve_map_path("pkg://failsafe_nav/maps/bay.yaml") == shipped
    assert resolve_map_path(str(tmp_path / "x.yaml")) == tmp_path / "x.yaml"
    env = make_env(load_config(["map=file", "map.path=crossing"]), num_envs=2)
    assert env.reset()["observation"].shape == (2, 74)
    with pytest.raises(
        MapFileError,
        match=r"map file bays does not exist: not a file, and the example maps are \['bay', 'crossing', 'open_field'\]",
    ):
        FileMap("bays")
    with pytest.raises(MapFileError, match="package 'no_such_pkg' is not installed"):
        FileMap("pkg://no_such_pkg/m.yaml")


@pytest.mark.slow
def test_map_path_without_map_file_gets_a_hint(tmp_path):
    with pytest.raises(ConfigError, match=r"^map.path needs map=file \(failsafe_nav.sim.maps.MixedMap generates"):
        load_config(["map.path=bay"])
    assert load_config(["map=file", "map.path=bay"]).map.path == "bay"
    result = run_main("failsafe_nav.train", "map.path=bay", f"hydra.run.dir={tmp_path / 'run'}")
    assert result.returncode == 2 and result.stderr.strip().endswith("add map=file")
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_a_crash_leaves_its_dir_with_the_traceback_and_the_log(user_package, tmp_path):
    run_dir = tmp_path / "run"
    result = run_cli(
        "failsafe_nav.train",
        "reward=broken",
        f"hydra.searchpath=[file://{user_package / 'my_conf'}]",
        f"hydra.run.dir={run_dir}",
        "train.progress_bar=false",
    )
    assert result.returncode == 1
    error = (run_dir / "error.txt").read_text()
    assert error.startswith("crash: Traceback") and "RuntimeError: deliberately broken" in error
    assert (run_dir / "train.log").is_file()


@pytest.mark.slow
def test_a_wheel_install_works_from_any_directory(tmp_path):
    wheels, site, source = tmp_path / "wheels", tmp_path / "site", tmp_path / "source"
    # build from a copy: an in-tree build would leave build/ in the checkout
    shutil.copytree(REPO / "failsafe_nav", source / "failsafe_nav", ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, source / name)
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            str(source),
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(wheels),
        ],
        check=True,
        capture_output=True,
        timeout=300,
    )
    wheel = next(wheels.glob("failsafe_nav-*.whl"))
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    assert {p.name for p in (site / "bin").iterdir()} >= {
        "failsafe-nav-train",
        "failsafe-nav-evaluate",
        "failsafe-nav-report",
        "failsafe-nav-bench",
    }
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    probe = (
        "import failsafe_nav; print(failsafe_nav.__file__); "
        "cfg = failsafe_nav.load_config(['map=file', 'map.path=bay', 'localiser=ekf_slam']); "
        "print(failsafe_nav.make_env(cfg, num_envs=2).reset()['observation'].shape[-1])"
    )
    env = {"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"}
    result = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, cwd=elsewhere, env=env, timeout=300
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.split() == [str(site / "failsafe_nav" / "__init__.py"), "74"]
    help_text = subprocess.run(
        [sys.executable, str(site / "bin" / "failsafe-nav-train"), "--help"],
        capture_output=True,
        text=True,
        cwd=elsewhere,
        env=env,
        timeout=300,
    ).stdout
    assert help_text.startswith("failsafe-nav-train") and "particle_filter_paper" in help_text


@pytest.mark.slow
def test_the_python_api_snippet_runs_verbatim_after_a_training_run(tmp_path):
    result = run_cli("failsafe_nav.train", *quiet_overrides(tmp_path), "recorder=none", cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-2000:]
    latest = tmp_path / "outputs" / "latest"
    assert latest.is_symlink() and (latest / "checkpoints" / "best.pt").is_file()
    assert "outputs/latest ->" in result.stdout
    usage = (REPO / "docs" / "usage.md").read_text()
    snippet = usage.split("## Python API\n```python\n", 1)[1].split("```", 1)[0]
    run = subprocess.run([sys.executable, "-c", snippet], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    assert re.fullmatch(r"\d+ goals reached in torch.Size\(\[8, 200\]\)\n", run.stdout)


@pytest.mark.slow
def test_a_run_updates_only_the_link_it_names(tmp_path):
    main_job = run_cli(
        "failsafe_nav.train", *quiet_overrides(tmp_path), "recorder=none", "train.latest_link=main_job", cwd=tmp_path
    )
    assert main_job.returncode == 0, main_job.stderr[-2000:]
    assert "outputs/main_job ->" in main_job.stdout and not (tmp_path / "outputs" / "latest").exists()
    target = (tmp_path / "outputs" / "main_job").resolve()
    smoke = run_cli(
        "failsafe_nav.train", *quiet_overrides(tmp_path), "recorder=none", "train.latest_link=null", cwd=tmp_path
    )
    assert smoke.returncode == 0, smoke.stderr[-2000:]
    assert (tmp_path / "outputs" / "main_job").resolve() == target  # the smoke run moved no link
    assert sorted(p.name for p in (tmp_path / "outputs").iterdir() if p.is_symlink()) == ["main_job"]
