"""Compact, exact checkpoints: the replay buffer packed without repeating observations, a finished
run that keeps only megabytes, and damaged or foreign checkpoints refused in one line."""

import io
import os

import pytest
import torch

from failsafe_nav import ConfigError, load_config
from failsafe_nav.agents.replay import pack_transitions, replay_state, unpack_transitions
from failsafe_nav.training.checkpoint import FORMAT_KEY, FORMAT_VERSION, CheckpointError, load_checkpoint
from failsafe_nav.training.memory import check_memory
from failsafe_nav.training.resume import existing_run
from failsafe_nav.training.trainer import Trainer
from tests.helpers import quiet_overrides

MAX_BYTES_PER_FRAME = 400
MAX_COMPLETED_RUN_MB = 20


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished run with the default network (74-512-512-5) and 3-step returns."""
    run_dir = tmp_path_factory.mktemp("run")
    overrides = [o for o in quiet_overrides(run_dir, "recorder=none") if not o.startswith("agent.hidden_sizes")]
    trainer = Trainer(load_config(overrides), run_dir)
    trainer.train()
    return run_dir, trainer


@pytest.mark.slow  # a training
def test_packed_replay_buffer_round_trips_bit_for_bit_and_stays_under_400_bytes_per_frame(finished):
    _, trainer = finished
    data = trainer.agent.buffer.storage[: len(trainer.agent.buffer)]
    ended = data.get(("next", "done")).squeeze(-1)
    assert ended.any() and (data.get("steps_to_next_obs") < 3).any()  # episode ends and short n-step tails
    packed = pack_transitions(data)
    restored = unpack_transitions(packed)
    for key in data.keys(include_nested=True, leaves_only=True):
        assert torch.equal(restored.get(key), data.get(key)), key
    next_observation = data.get(("next", "observation"))
    # a terminal observation is no stored frame's observation: it is the one kind kept as a row
    assert len(packed["next_observation_extra"]) <= trainer.episodes + trainer.cfg.env.num_envs
    assert not torch.equal(next_observation[ended][0], data.get("observation")[ended][0])
    buffer = io.BytesIO()
    torch.save(replay_state(trainer.agent.buffer), buffer)
    per_frame = buffer.getbuffer().nbytes / len(trainer.agent.buffer)
    unpacked = io.BytesIO()
    torch.save(data.clone(), unpacked)  # the layout before packing: every observation twice
    assert per_frame <= MAX_BYTES_PER_FRAME < unpacked.getbuffer().nbytes / len(trainer.agent.buffer)


@pytest.mark.slow
def test_a_finished_run_keeps_megabytes_unless_told_to_keep_its_buffer(finished, tmp_path):
    run_dir, trainer = finished
    folder = run_dir / "checkpoints"
    assert sum(p.stat().st_size for p in folder.glob("*.pt")) <= MAX_COMPLETED_RUN_MB * 1e6
    assert load_checkpoint(folder / "latest.pt")["agent"]["replay"] is None
    assert trainer.save()  # while training, latest.pt holds the buffer
    assert load_checkpoint(folder / "latest.pt")["agent"]["replay"]["data"] is not None
    kept = Trainer(load_config(quiet_overrides(tmp_path, "recorder=none", "agent.keep_replay_buffer=true")), tmp_path)
    kept.train()
    replay = load_checkpoint(tmp_path / "checkpoints" / "latest.pt")["agent"]["replay"]
    assert len(replay["data"]["transitions"]) == len(kept.agent.buffer) == 2048


@pytest.mark.slow  # a training
def test_a_truncated_latest_pt_is_refused_and_left_as_it_is(finished, tmp_path):
    run_dir, trainer = finished
    latest = tmp_path / "checkpoints" / "latest.pt"
    latest.parent.mkdir()
    whole = (run_dir / "checkpoints" / "latest.pt").read_bytes()
    latest.write_bytes(whole[: len(whole) // 2])
    with pytest.raises(CheckpointError, match=r"output dir .*: checkpoint .*latest.pt is unreadable \(.*\): truncated"):
        existing_run(trainer.cfg, tmp_path)
    assert latest.read_bytes() == whole[: len(whole) // 2]  # nothing overwritten, no fresh start


@pytest.mark.slow  # a training
def test_a_checkpoint_of_another_format_is_refused_for_resume(finished, tmp_path):
    run_dir, trainer = finished
    state = load_checkpoint(run_dir / "checkpoints" / "latest.pt")
    state[FORMAT_KEY] = 1
    (tmp_path / "checkpoints").mkdir()
    torch.save(state, tmp_path / "checkpoints" / "latest.pt")
    with pytest.raises(CheckpointError, match=f"has format 1; this failsafe-nav resumes format {FORMAT_VERSION} only"):
        existing_run(trainer.cfg, tmp_path)


def test_a_configuration_too_large_for_memory_is_refused_naming_its_keys():
    cfg = load_config(["localiser=particle_filter", "localiser.num_particles=2000000", "env.num_envs=8"])
    with pytest.raises(
        ConfigError,
        match=r"needs about \d+\.\d GB of memory, more than the 24.0 GB available: "
        r"particle filter .*localiser.num_particles=2000000 x \d+ landmark slots x env.num_envs=8",
    ):
        check_memory(cfg, available=24e9)
    check_memory(load_config(["localiser=particle_filter"]), available=24e9)
    with pytest.raises(ConfigError, match=r"replay buffer .* \(agent.buffer_size=100000000\)"):
        check_memory(load_config(["agent.buffer_size=100000000"]), available=24e9)


def test_envs_too_large_for_the_gpu_are_refused_before_they_are_built():
    from failsafe_nav.training.memory import check_device_memory

    cfg = load_config(["localiser=ekf_slam", "env.num_envs=65536", "train.frames_per_batch=65536"])
    with pytest.raises(
        ConfigError, match=r"the envs need about \d+\.\d GB of cuda memory, more than the 8.0 GB free: EKF-SLAM"
    ):
        check_device_memory(cfg, "cuda", free=8e9)
    check_device_memory(load_config(["localiser=ekf_slam"]), "cuda", free=8e9)  # the default fits
    check_device_memory(cfg, "cpu")  # the CPU: host memory is check_memory's


def test_a_cuda_graph_of_the_policy_on_a_cpu_is_refused_in_one_line(tmp_path):
    from failsafe_nav.training.trainer import Trainer

    cfg = load_config(["device=cpu", "train.cudagraph_policy=true", "logger=none", "recorder=none"])
    with pytest.raises(ConfigError, match=r"^train.cudagraph_policy=true needs a CUDA device, not device=cpu$"):
        Trainer(cfg, tmp_path)
    assert not (tmp_path / "checkpoints").exists()


def test_torchrls_collector_options_reach_the_collector(tmp_path, monkeypatch):
    import failsafe_nav.training.trainer as trainer_module

    seen = {}

    class Stop(Exception):
        pass

    def spy(*args, **kwargs):
        seen.update(kwargs)
        raise Stop

    monkeypatch.setattr(trainer_module, "Collector", spy)
    cfg = load_config(["train.compile_policy=true", "train.no_cuda_sync=true", "logger=none", "recorder=none"])
    with pytest.raises(Stop):
        trainer_module.Trainer(cfg, tmp_path).train()
    assert seen["compile_policy"] is True and seen["no_cuda_sync"] is True and seen["cudagraph_policy"] is None


@pytest.mark.slow  # a training
def test_a_finished_run_started_again_trains_nothing_and_warns_of_no_missing_buffer(finished, caplog):
    """Its latest.pt holds no replay buffer (a finished run's), which matters only to a run that
    trains on: the same command again logs 'nothing left to train' and no buffer warning."""
    import logging

    from failsafe_nav.training.resume import existing_run as state_of

    run_dir, trainer = finished
    with caplog.at_level(logging.INFO):
        again = Trainer(trainer.cfg, run_dir, resume=state_of(trainer.cfg, run_dir))
    assert again.frames == trainer.frames and not again.agent.continues_training
    assert "replay buffer" not in caplog.text


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full (Linux)")
def test_a_full_disk_during_a_checkpoint_keeps_the_previous_one_and_says_so(tmp_path):
    from failsafe_nav.training.checkpoint import LATEST, CheckpointWriteError, save_checkpoint

    first = save_checkpoint({"frames": 1024, "weights": torch.arange(4.0)}, tmp_path)
    before = first.read_bytes()
    # the temporary file points at /dev/full: every write to it fails with ENOSPC, as on a full disk
    (tmp_path / "checkpoints" / f"{LATEST}.partial").symlink_to("/dev/full")
    with pytest.raises(CheckpointWriteError, match=r"latest.pt could not be written \(.*MiB free\): the previous"):
        save_checkpoint({"frames": 2048, "weights": torch.zeros(100_000)}, tmp_path)
    assert first.read_bytes() == before and torch.load(first)["frames"] == 1024
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == [LATEST]  # no partial left


def test_a_training_run_that_cannot_write_its_checkpoint_stops_in_one_line_with_the_last_one_intact(
    tmp_path, monkeypatch
):
    from failsafe_nav.training import trainer as trainer_module
    from failsafe_nav.training.checkpoint import CheckpointWriteError, save_checkpoint

    calls = []

    def failing_second(state, run_dir, name="latest.pt"):
        calls.append(name)
        if len(calls) == 2:
            raise CheckpointWriteError(f"{run_dir}/checkpoints/{name} could not be written (No space left on device)")
        return save_checkpoint(state, run_dir, name)

    monkeypatch.setattr(trainer_module, "save_checkpoint", failing_second)
    trainer = Trainer(load_config(quiet_overrides(tmp_path, "recorder=none")), tmp_path)
    with pytest.raises(CheckpointWriteError) as caught:
        trainer.train()
    trainer.lock.release()
    assert load_checkpoint(tmp_path / "checkpoints" / "latest.pt", "cpu")["frames"] == 1024
    assert caught.value.label == "checkpoint error"  # the entry points' one line starts with it


def test_a_run_that_predates_a_key_at_its_default_is_the_same_run_and_any_other_change_is_not():
    """A run saved before ``eval.extra_evaluations`` and ``agent.double_dqn`` existed continues
    under the code that has them at their defaults (they keep the old behaviour); the same keys set
    otherwise, or a key the run had and the code lost, are differences that refuse it."""
    from omegaconf import OmegaConf

    from failsafe_nav.training.resume import config_differences, with_new_keys

    current = OmegaConf.to_container(load_config(["recorder=none"]), resolve=True)
    saved = OmegaConf.to_container(load_config(["recorder=none"]), resolve=True)
    del saved["eval"]["extra_evaluations"], saved["agent"]["double_dqn"]
    assert config_differences(saved, current) == []
    changed = OmegaConf.to_container(load_config(["recorder=none", "agent.double_dqn=false"]), resolve=True)
    assert config_differences(saved, changed) == ["agent.double_dqn: absent (the run took True) -> False"]
    saved["train"]["retired_key"] = 3
    assert config_differences(saved, current) == ["train.retired_key: 3 -> None"]
    # resume= reads the run's own config: the root keys it predates take their defaults
    assert with_new_keys(saved).eval.extra_evaluations is True
    assert with_new_keys(saved).train.total_frames == saved["train"]["total_frames"]


def test_a_run_that_predates_the_fused_adam_default_took_foreach_and_continues_with_it():
    """``agent.adam`` is the exception to that rule (training/resume.py PREDATED_VALUES): its default
    (fused) rounds otherwise than what the runs before it took (foreach). Such a run is that run at
    foreach only, and resume= continues it with foreach."""
    from omegaconf import OmegaConf

    from failsafe_nav.training.resume import config_differences, with_new_keys

    def composed(*overrides):
        return OmegaConf.to_container(load_config(["recorder=none", *overrides]), resolve=True)

    saved = composed()
    assert saved["agent"]["adam"] == "fused"
    del saved["agent"]["adam"]
    assert config_differences(saved, composed()) == ["agent.adam: absent (the run took 'foreach') -> 'fused'"]
    assert config_differences(saved, composed("agent.adam=foreach")) == []
    assert with_new_keys(saved).agent.adam == "foreach"
    assert with_new_keys(composed("agent.adam=fused")).agent.adam == "fused"  # a run that has the key keeps it
    ppo = composed("agent=ppo")
    assert "adam" not in ppo["agent"] and "adam" not in with_new_keys(ppo).agent  # not a key of PPO's


@pytest.mark.slow  # a training
def test_a_finished_run_that_predates_a_key_is_continued_by_the_same_command(finished, tmp_path):
    """The same sweep started again after a key was added (its default keeping the old behaviour)
    finds its finished run instead of refusing it as another run."""
    run_dir, trainer = finished
    state = load_checkpoint(run_dir)
    del state["config"]["eval"]["extra_evaluations"]
    torch.save(state, tmp_path / "latest.pt")
    copy = tmp_path / "copy"
    (copy / "checkpoints").mkdir(parents=True)
    (tmp_path / "latest.pt").rename(copy / "checkpoints" / "latest.pt")
    assert existing_run(trainer.cfg, copy)["frames"] == trainer.frames
    other = trainer.cfg.copy()
    other.eval.extra_evaluations = False
    refused = r"another run .*eval.extra_evaluations: absent \(the run took True\) -> False"
    with pytest.raises(CheckpointError, match=refused):
        existing_run(other, copy)


@pytest.mark.slow  # a training
def test_a_finished_run_started_again_returns_its_metrics_without_evaluating_again(finished, tmp_path, monkeypatch):
    """The same sweep rerun for more seeds: a finished job's metrics.json (of the checkpoint's
    frames) stands, and nothing is trained or evaluated; one that stopped before its held-out
    evaluation wrote it evaluates again."""
    import json
    import shutil

    run_dir, trainer = finished
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    stored = json.loads((copy / "metrics.json").read_text())

    def no_evaluation(*args, **kwargs):
        raise AssertionError("a finished run was evaluated again")

    monkeypatch.setattr(Trainer, "final_evaluation", no_evaluation)
    summary = Trainer(trainer.cfg, copy, resume=existing_run(trainer.cfg, copy)).train()
    assert summary["success_rate"] == stored["success_rate"] and summary["train_frames"] == trainer.frames
    assert "config" not in summary
    # metrics.json of an earlier, shorter end (or none): the held-out evaluation runs again
    (copy / "metrics.json").write_text(json.dumps({**stored, "train_frames": trainer.frames - 256}))
    monkeypatch.setattr(Trainer, "final_evaluation", lambda self, extra, output_dir=None: {"evaluated": True})
    assert Trainer(trainer.cfg, copy, resume=existing_run(trainer.cfg, copy)).train() == {"evaluated": True}
