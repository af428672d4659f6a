import json
import signal
import subprocess
import sys
import time

import pytest
import torch

from failsafe_nav import load_config
from failsafe_nav.training.checkpoint import load_checkpoint
from failsafe_nav.training.trainer import Trainer, TrainingInterrupted
from tests.helpers import quiet_overrides, read_logs, run_cli

pytestmark = pytest.mark.slow  # trainings, subprocesses or sweeps: the slow tier

RUN = [
    "train.total_frames=3072",
    "train.validation_every_frames=1024",
    "train.checkpoint_every_frames=1024",
    "eval.episodes=8",
    "recorder=none",
    "train.log_every_batches=1",
]


def stop_at(trainer: Trainer, frames: int) -> None:
    """Deliver SIGTERM to the trainer once ``frames`` frames are collected, as a signal would."""
    learn = trainer.agent.learn

    def learn_then_maybe_stop(data, collected):
        out = learn(data, collected)
        if trainer.frames >= frames and not trainer.stop_requested:
            trainer.request_stop(signal.SIGTERM)
        return out

    trainer.agent.learn = learn_then_maybe_stop


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("straight")
    trainer = Trainer(load_config(quiet_overrides(run_dir, *RUN)), run_dir)
    return run_dir, trainer, trainer.train()


@pytest.mark.parametrize("interrupt_at", [768, 1280])  # mid-interval: not on a checkpoint boundary
def test_interrupted_and_resumed_run_equals_an_uninterrupted_one(tmp_path, uninterrupted, interrupt_at):
    straight_dir, straight, straight_summary = uninterrupted
    cfg = load_config(quiet_overrides(tmp_path, *RUN))
    first = Trainer(cfg, tmp_path)
    stop_at(first, interrupt_at)
    with pytest.raises(TrainingInterrupted, match=f"SIGTERM at {interrupt_at} frames"):
        first.train()
    state = load_checkpoint(tmp_path)
    assert state["frames"] == interrupt_at and len(state["agent"]["replay"]["data"]["transitions"]) == interrupt_at

    resumed = Trainer(cfg, tmp_path, resume=state)
    summary = resumed.train()
    assert (resumed.frames, resumed.episodes, resumed.updates) == (straight.frames, straight.episodes, straight.updates)
    assert len(resumed.agent.buffer) == len(straight.agent.buffer) == 3072
    size = len(straight.agent.buffer)
    assert torch.equal(
        resumed.agent.buffer.storage[:size]["observation"], straight.agent.buffer.storage[:size]["observation"]
    )
    for key in (
        "success_rate",
        "collision_rate",
        "mean_return",
        "position_error_rmse",
        "selected_frames",
        "train_episodes",
    ):
        assert summary[key] == straight_summary[key], key
    assert read_logs(tmp_path) == read_logs(straight_dir)  # the CSV log continued, no repeated steps


def test_sigint_writes_a_checkpoint_and_a_rerun_or_resume_continues_in_place(tmp_path):
    run_dir = tmp_path / "run"
    overrides = [
        *quiet_overrides(tmp_path, "recorder=none", "train.log_every_batches=1", "eval.episodes=8"),
        f"hydra.run.dir={run_dir}",
    ]
    process = subprocess.Popen(
        [sys.executable, "-m", "failsafe_nav.train", *overrides, "train.total_frames=200000"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    log = run_dir / "logs" / "train" / "scalars" / "train" / "episodes.csv"
    deadline = time.monotonic() + 120
    while not (log.is_file() and log.read_text().count("\n") >= 3) and time.monotonic() < deadline:
        time.sleep(0.2)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 128 + signal.SIGINT, err[-2000:]
    assert "interrupted by SIGINT at" in err and f"resume={run_dir}" in err
    frames = load_checkpoint(run_dir)["frames"]
    assert frames >= 3 * 256

    def steps():
        return [int(line.split(",")[0]) for line in log.read_text().splitlines()]

    # the same command again (a requeued cluster job) continues from the checkpoint in its dir
    rerun = run_cli("failsafe_nav.train", *overrides, f"train.total_frames={frames + 512}")
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    assert steps() == sorted(set(steps())) and steps()[-1] == frames + 512
    # resume= names the run from anywhere
    result = run_cli(
        "failsafe_nav.train",
        f"resume={run_dir}",
        f"train.total_frames={frames + 1024}",
        f"hydra.run.dir={tmp_path / 'resume_job'}",
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert steps() == sorted(set(steps())) and steps()[-1] == frames + 1024
    assert json.loads((run_dir / "metrics.json").read_text())["train_frames"] == frames + 1024
    # a different run is never written over the one in that dir
    other = run_cli("failsafe_nav.train", *overrides, "train.total_frames=512", "env.dt=0.1")
    assert other.returncode == 2
    assert f"output dir {run_dir} holds another run" in other.stderr and "env.dt: 0.25 -> 0.1" in other.stderr
    assert load_checkpoint(run_dir)["frames"] == frames + 1024


@pytest.mark.parametrize("association", ["known", "nearest"])  # nearest: tentative landmarks in the state
def test_interrupted_and_resumed_ekf_slam_run_equals_an_uninterrupted_one(tmp_path, association):
    overrides = ("localiser=ekf_slam", f"localiser.association={association}")
    cfg_for = lambda run_dir: load_config(quiet_overrides(run_dir, *RUN, *overrides))  # noqa: E731
    straight_dir, interrupted_dir = tmp_path / "straight", tmp_path / "interrupted"
    straight = Trainer(cfg_for(straight_dir), straight_dir)
    straight_summary = straight.train()
    first = Trainer(cfg_for(interrupted_dir), interrupted_dir)
    stop_at(first, 1280)
    with pytest.raises(TrainingInterrupted):
        first.train()
    state = load_checkpoint(interrupted_dir)
    localiser_state = state["resume"]["env"]["transforms"][0]
    assert set(localiser_state) == {
        *("mean", "covariance", "slot_of", "slots_used", "prior_pose", "first_map", "dropped"),
        *("sightings", "unseen"),
    }
    assert int(localiser_state["slots_used"].sum()) > 0  # the filter's map was saved mid-episode
    if association == "nearest":  # tentative and confirmed landmarks both in the saved state
        sightings = localiser_state["sightings"][:, :-1]
        assert bool((sightings >= 3).any()) and bool(((sightings > 0) & (sightings < 3)).any())
    resumed = Trainer(cfg_for(interrupted_dir), interrupted_dir, resume=state)
    summary = resumed.train()
    assert torch.equal(
        resumed.agent.buffer.storage[:3072]["observation"], straight.agent.buffer.storage[:3072]["observation"]
    )
    for key in ("success_rate", "mean_return", "position_error_rmse", "position_nees_mean", "nees_within_95_fraction"):
        assert summary[key] == straight_summary[key], key
    assert summary["position_nees_mean"] is not None


def test_a_run_that_predates_the_adam_key_continues_with_foreach_adam_bit_for_bit(tmp_path):
    """A run written before ``agent.adam`` existed took foreach Adam; interrupted and continued with
    ``resume=`` under the code whose default is fused, it continues with foreach (training/resume.py
    PREDATED_VALUES) and ends with the weights of the uninterrupted foreach run, where the fused
    default ends elsewhere."""
    from failsafe_nav.training.resume import resume_config

    def weights(trainer):
        return list(trainer.agent.actor.state_dict().values())

    straight = {}
    for kernel in ("foreach", "fused"):
        run_dir = tmp_path / kernel
        straight[kernel] = Trainer(load_config(quiet_overrides(run_dir, *RUN, f"agent.adam={kernel}")), run_dir)
        straight[kernel].train()
    run_dir = tmp_path / "interrupted"
    first = Trainer(load_config(quiet_overrides(run_dir, *RUN, "agent.adam=foreach")), run_dir)
    stop_at(first, 1280)
    with pytest.raises(TrainingInterrupted):
        first.train()
    first.lock.release()
    state = load_checkpoint(run_dir)
    del state["config"]["agent"]["adam"]  # as the code before the key wrote it
    torch.save(state, run_dir / "checkpoints" / "latest.pt")
    cfg, state = resume_config(load_config([f"resume={run_dir}"]), [f"resume={run_dir}"])
    assert cfg.agent.adam == "foreach" and state["frames"] == 1280
    resumed = Trainer(cfg, run_dir, resume=state)
    resumed.train()
    assert resumed.frames == straight["foreach"].frames == 3072
    assert all(torch.equal(a, b) for a, b in zip(weights(resumed), weights(straight["foreach"]), strict=True))
    assert not all(
        torch.equal(a, b) for a, b in zip(weights(straight["fused"]), weights(straight["foreach"]), strict=True)
    )
