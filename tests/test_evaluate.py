import csv
import json

import pytest

from failsafe_nav import load_config
from failsafe_nav.training.trainer import Trainer
from tests.helpers import quiet_overrides, run_cli, run_main

pytestmark = pytest.mark.slow  # trainings, subprocesses or sweeps: the slow tier

EVAL = ["eval.episodes=6", "eval.trace_episodes=2", "recorder.episodes=2"]


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("run")
    cfg = load_config(quiet_overrides(run_dir, *EVAL, "+experiment=paper_ablation"))
    summary = Trainer(cfg, run_dir).train()
    return run_dir, summary


def test_training_writes_the_held_out_evaluation_and_the_particle_filter_one(trained_run):
    run_dir, summary = trained_run
    metrics = json.loads((run_dir / "metrics.json").read_text())
    for key in ("success_rate", "collision_rate", "lost_rate", "timeout_rate"):
        low, high = metrics[f"{key}_ci95"]
        assert low <= metrics[key] <= high
    assert metrics["episodes"] == 6 and metrics["position_error_rmse"] == 0.0  # trained with ground truth
    # NEES has no meaning for an exact estimate: null, not 0 or NaN
    assert metrics["position_nees_mean"] is None and metrics["nees_within_95_fraction"] is None
    assert metrics["config"]["localiser"]["_target_"].endswith("GroundTruthLocaliser")
    under = json.loads((run_dir / "eval_under" / "particle_filter" / "metrics.json").read_text())
    assert under["config"]["localiser"]["_target_"].endswith("ParticleFilterLocaliser")
    assert under["position_error_rmse"] > 0
    assert under["position_nees_mean"] > 0 and 0 <= under["nees_within_95_fraction"] <= 1
    assert under["config"]["localiser"]["proposal"] == "fastslam1"  # the paper's filter
    assert metrics["under"]["particle_filter"]["success_rate"] == under["success_rate"]
    assert len(list((run_dir / "recordings").glob("*.rrd"))) == 2


def test_evaluate_a_run_dir_under_another_localiser(trained_run, tmp_path):
    run_dir, _ = trained_run
    out = tmp_path / "eval"
    result = run_cli(
        "failsafe_nav.evaluate",
        f"checkpoint={run_dir}",
        "localiser=particle_filter_paper",
        "+localiser@eval.under.ground_truth=ground_truth",
        *EVAL,
        f"hydra.run.dir={out}",
    )
    assert result.returncode == 0, result.stderr
    assert "position NEES mean" in result.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    required = [
        "success_rate",
        "collision_rate",
        "lost_rate",
        "timeout_rate",
        "position_error_mean",
        "position_error_rmse",
        "position_error_max",
        "lost_step_fraction",
        "path_length",
        "spl",
        "mean_return",
        "episodes",
        "config",
        "heading_error_rmse",
        "position_nees_mean",
        "position_nees_median",
        "nees_within_95_fraction",
    ]
    assert set(required) <= set(metrics)
    assert metrics["config"]["localiser"]["_target_"].endswith("ParticleFilterLocaliser")
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert len(rows) == 6
    rates = sum(row["outcome"] == "success" for row in rows) / 6
    assert rates == pytest.approx(metrics["success_rate"])
    # the same seeded episodes as the run's own evaluation under the particle filter
    under = json.loads((run_dir / "eval_under" / "particle_filter" / "metrics.json").read_text())
    assert metrics["success_rate"] == under["success_rate"]
    assert metrics["position_error_rmse"] == pytest.approx(under["position_error_rmse"])
    assert sorted(p.name for p in (out / "recordings").iterdir()) == ["episode_000.rrd", "episode_001.rrd"]
    # and the extra evaluations of eval.under, as a training run ends with them
    truth = json.loads((out / "eval_under" / "ground_truth" / "metrics.json").read_text())
    assert truth["episodes"] == 6 and truth["position_error_rmse"] == 0.0
    assert truth["config"]["localiser"]["_target_"].endswith("GroundTruthLocaliser")


@pytest.mark.parametrize(
    "args, message",
    [
        (
            ["checkpoint=/no/such/run"],
            "checkpoint error: checkpoint=/no/such/run: checkpoint /no/such/run does not exist",
        ),
        ([], "checkpoint error: checkpoint is required"),
        (["env.n_bins=12"], "fit the env's chain (observation size 26, 5 actions): its module.0.module"),
    ],
)
def test_evaluate_errors_are_one_line(trained_run, tmp_path, args, message):
    run_dir, _ = trained_run
    if args == ["env.n_bins=12"]:
        args = [f"checkpoint={run_dir}", *args]
    result = run_main("failsafe_nav.evaluate", *args, f"hydra.run.dir={tmp_path / 'eval'}")
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_evaluate_takes_over_the_training_runs_overrides(trained_run, tmp_path):
    run_dir, _ = trained_run
    (run_dir / ".hydra").mkdir(exist_ok=True)
    (run_dir / ".hydra" / "overrides.yaml").write_text(
        "- map=corridor\n- env.max_steps=60\n- hydra.run.dir=elsewhere\n"
    )
    try:
        out = tmp_path / "eval"
        result = run_cli(
            "failsafe_nav.evaluate", f"checkpoint={run_dir}", "env.max_steps=40", *EVAL, f"hydra.run.dir={out}"
        )
        assert result.returncode == 0, result.stderr
        metrics = json.loads((out / "metrics.json").read_text())
        assert metrics["training_overrides"] == ["map=corridor"]
        assert metrics["config"]["map"]["_target_"].endswith("CorridorMap")
        assert metrics["config"]["env"]["max_steps"] == 40  # this command's override wins
        assert metrics["mean_length"] <= 40
    finally:
        (run_dir / ".hydra" / "overrides.yaml").unlink()


def test_plots_and_recordings_name_the_outcome_classify_gives():
    """A believed arrival with the lost flag set under a reward whose lost case is off: the
    trajectory plot's title and the recording's last event say false goal, as the tables do."""
    import numpy as np

    from failsafe_nav.recording.rerun_recorder import events
    from failsafe_nav.reporting.plots import episode_outcome
    from failsafe_nav.transforms import TERMINATION_CAUSES

    goal = TERMINATION_CAUSES.index("goal_believed")
    episode = {
        "lost": np.array([False, True, True]),
        "collision": np.zeros(3, dtype=bool),
        "reached_goal": np.array([False, False, True]),
        "success": np.zeros(3, dtype=bool),
        "terminated": np.array([False, False, True]),
        "termination": np.array([0, 0, goal]),
    }
    assert episode_outcome(episode) == "false goal"
    last = "episode over after 2 steps: failure (false_goal), ended by goal_believed"
    assert events(episode, "false_goal")[-1][2] == last
    episode["success"][-1] = True
    assert episode_outcome(episode) == "success"
    assert episode_outcome({k: v for k, v in episode.items() if k != "termination"}).startswith("unknown")


def test_a_run_with_a_users_own_options_evaluates_with_no_extra_flag(tmp_path):
    """The training run's search path is the evaluation's too; an agent= that does not match the
    checkpoint is refused in one line, leaving no run dir."""
    conf = tmp_path / "user_conf"
    (conf / "agent").mkdir(parents=True)
    (conf / "reward").mkdir()
    (conf / "agent" / "small_dqn.yaml").write_text("defaults:\n  - dqn\n  - _self_\nname: small_dqn\n")
    (conf / "reward" / "eager.yaml").write_text("defaults:\n  - failsafe\n  - _self_\nr_goal: 900.0\n")
    run = tmp_path / "run"
    tiny = [
        "train.total_frames=512",
        "agent.init_random_frames=256",
        "env.num_envs=8",
        "train.validation_episodes=4",
        "eval.episodes=4",
        "eval.stop_confidences=[]",
        "recorder=none",
        "train.progress_bar=false",
        "agent.buffer_size=1024",
        "agent.hidden_sizes=[16]",
    ]
    trained = run_cli(
        "failsafe_nav.train", f"hydra.searchpath=[file://{conf}]", "agent=small_dqn", "reward=eager",
        *tiny, f"hydra.run.dir={run}", cwd=tmp_path,
    )  # fmt: skip
    assert trained.returncode == 0, trained.stderr
    evaluated = run_cli(
        "failsafe_nav.evaluate", f"checkpoint={run}", "eval.episodes=4", "recorder=none",
        f"hydra.run.dir={tmp_path / 'eval'}", cwd=tmp_path,
    )  # fmt: skip
    assert evaluated.returncode == 0, evaluated.stderr
    metrics = json.loads((tmp_path / "eval" / "metrics.json").read_text())
    assert metrics["config"]["reward"]["r_goal"] == 900.0 and metrics["config"]["agent"]["name"] == "small_dqn"
    refused = run_cli(
        "failsafe_nav.evaluate", f"checkpoint={run}", "agent=ppo", f"hydra.run.dir={tmp_path / 'refused'}",
        cwd=tmp_path,
    )  # fmt: skip
    assert refused.returncode == 2
    assert refused.stderr.strip() == (
        f"checkpoint error: agent=ppo does not match the agent the checkpoint was trained with "
        f"(agent=small_dqn, checkpoint={run}): drop agent= to evaluate it"
    )
    assert not (tmp_path / "refused").exists()


def test_a_checkpoint_copied_out_of_its_run_evaluates_with_the_config_it_stores(tmp_path):
    run_dir = tmp_path / "run"
    # a 76-d observation (the belief's spread appended): the default config's 74 would not fit it
    cfg = load_config(quiet_overrides(run_dir, *EVAL, "env.observe_uncertainty=true", "map=corridor"))
    Trainer(cfg, run_dir).train()
    loose = tmp_path / "elsewhere" / "main_job.pt"
    loose.parent.mkdir()
    loose.write_bytes((run_dir / "checkpoints" / "best.pt").read_bytes())
    out = tmp_path / "eval"
    result = run_main("failsafe_nav.evaluate", f"checkpoint={loose}", "env.max_steps=40", *EVAL, f"hydra.run.dir={out}")
    assert result.returncode == 0, result.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["config"]["env"]["observe_uncertainty"] is True
    assert metrics["config"]["map"]["_target_"].endswith("CorridorMap")
    assert metrics["config"]["env"]["max_steps"] == 40 and metrics["mean_length"] <= 40  # this command's key wins
    assert "env (stored in the checkpoint)" in metrics["training_overrides"]
    # a group this command chooses is its own, the rest still the stored config
    out = tmp_path / "eval_pf"
    result = run_main(
        "failsafe_nav.evaluate", f"checkpoint={loose}", "localiser=dead_reckoning", *EVAL, f"hydra.run.dir={out}"
    )
    assert result.returncode == 0, result.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["config"]["localiser"]["_target_"].endswith("DeadReckoningLocaliser")
    assert metrics["config"]["map"]["_target_"].endswith("CorridorMap")
