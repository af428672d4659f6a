"""Multirun sweeps through Hydra's launchers, on tiny jobs."""

import json

import pytest
import yaml

from tests.helpers import run_cli

pytestmark = pytest.mark.slow  # trainings, subprocesses or sweeps: the slow tier

TINY = [
    "train.total_frames=512",
    "agent.init_random_frames=256",
    "train.validation_every_frames=0",
    "train.validation_episodes=4",
    "train.checkpoint_every_frames=0",
    "train.progress_bar=false",
    "env.num_envs=4",
    "train.frames_per_batch=128",
    "agent.buffer_size=1024",
    "agent.batch_size=16",
    "agent.updates_per_batch=8",
    "agent.hidden_sizes=[16]",
    "eval.episodes=4",
    "recorder=none",
    "logger=none",
]


def job_dirs(sweep_dir) -> dict[str, object]:
    """The job dirs of a sweep keyed by the set of their overrides."""
    jobs = {}
    for path in sweep_dir.rglob(".hydra/overrides.yaml"):
        jobs[frozenset(yaml.safe_load(path.read_text()))] = path.parent.parent
    return jobs


def job_dir(sweep_dir, *overrides: str):
    matches = [path for key, path in job_dirs(sweep_dir).items() if set(overrides) <= key]
    assert len(matches) == 1, f"{overrides} matches {matches}"
    return matches[0]


@pytest.mark.parametrize("launcher", ["basic", "joblib"])
def test_a_bad_job_fails_alone(tmp_path, launcher):
    extra = [] if launcher == "basic" else ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]
    result = run_cli("failsafe_nav.train", "-m", "env.dt=0.25,-1", *TINY, *extra, f"hydra.sweep.dir={tmp_path}")
    assert result.returncode == 2, result.stderr[-2000:]
    good, bad = job_dir(tmp_path, "env.dt=0.25"), job_dir(tmp_path, "env.dt=-1")
    assert len(bad.name) <= 180 and bad.name != good.name
    assert json.loads((good / "metrics.json").read_text())["episodes"] == 4
    assert not (bad / "metrics.json").exists()
    assert (bad / "error.txt").read_text().strip() == "config error: env.dt=-1.0 is not allowed: expected a number > 0"
    assert "1 job(s) of the sweep failed" in result.stderr
    assert "Traceback" not in result.stderr


def test_paper_ablation_through_submitit_local(tmp_path):
    result = run_cli(
        "failsafe_nav.train",
        "-m",
        "+experiment=paper_ablation",
        "localiser=ground_truth",
        "reward=baseline,failsafe",
        "seed=0",
        *TINY,
        "hydra/launcher=submitit_local",
        "hydra.launcher.timeout_min=10",
        f"hydra.sweep.dir={tmp_path}",
    )
    assert result.returncode == 0, result.stderr[-2000:]
    jobs = [job_dir(tmp_path, "reward=baseline"), job_dir(tmp_path, "reward=failsafe")]
    for job in jobs:
        metrics = json.loads((job / "metrics.json").read_text())
        assert metrics["under"]["particle_filter"]["episodes"] == 4
        assert (job / "eval_under" / "particle_filter" / "episodes.csv").is_file()


def test_a_sweep_reports_its_own_launchs_failures_and_leaves_another_runs_dir_alone(tmp_path):
    """One job dir, three launches: a bad value fails (error.txt); the same job done right succeeds
    and its old error.txt goes (the sweep exits 0, the report sees a finished run); a job with
    another config refused there fails the sweep and leaves that run as it was (no error.txt
    beside its metrics.json, which would hide it from a report)."""
    job = ["hydra.sweep.subdir=job", f"hydra.sweep.dir={tmp_path}"]
    bad = run_cli("failsafe_nav.train", "-m", "seed=0", *TINY, "env.dt=-1", *job)
    assert bad.returncode == 2 and (tmp_path / "job" / "error.txt").is_file()
    first = run_cli("failsafe_nav.train", "-m", "seed=0", *TINY, *job)
    assert first.returncode == 0, first.stderr[-2000:]
    assert not (tmp_path / "job" / "error.txt").exists() and "failed" not in first.stderr
    metrics = (tmp_path / "job" / "metrics.json").read_text()
    other = run_cli("failsafe_nav.train", "-m", "seed=0", *TINY, "env.dt=0.1", *job)
    assert other.returncode == 2 and "holds another run" in other.stderr and "env.dt: 0.25 -> 0.1" in other.stderr
    assert "1 job(s) of the sweep failed" in other.stderr
    assert not (tmp_path / "job" / "error.txt").exists()
    assert (tmp_path / "job" / "metrics.json").read_text() == metrics
