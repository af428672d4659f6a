import json

import pytest

from failsafe_nav import load_config
from failsafe_nav.training.trainer import Trainer
from tests.helpers import quiet_overrides, read_logs

pytestmark = pytest.mark.slow  # trainings, subprocesses or sweeps: the slow tier

TIMINGS = {"train_seconds", "train_frames_per_s"}


def run(run_dir, *extra):
    cfg = load_config(
        quiet_overrides(
            run_dir,
            "localiser=particle_filter",
            "localiser.num_particles=20",
            "recorder=none",
            "train.log_every_batches=1",
            "train.validation_every_frames=1024",
            *extra,
        )
    )
    Trainer(cfg, run_dir).train()
    metrics = json.loads((run_dir / "metrics.json").read_text())
    return {k: v for k, v in metrics.items() if k not in TIMINGS}, read_logs(run_dir)


def test_same_seed_gives_bit_identical_metrics_and_logs(tmp_path):
    first_metrics, first_logs = run(tmp_path / "a")
    second_metrics, second_logs = run(tmp_path / "b")
    assert first_metrics == second_metrics  # floats compared exactly
    assert first_logs == second_logs and len(first_logs["train/episodes.csv"].splitlines()) == 8
    other_metrics, other_logs = run(tmp_path / "c", "seed=1")
    assert other_logs["train/loss.csv"] != first_logs["train/loss.csv"]
