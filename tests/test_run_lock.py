"""One writer per run dir: a live second writer refused in one line, a dead one's lock taken over,
and a sweep killed with -9 whose workers stop and whose rerun gives an uninterrupted sweep's logs."""

import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from failsafe_nav.training.run_lock import LOCK_FILE, RunDirBusy, RunLock
from tests.helpers import read_logs
from tests.test_sweep import job_dir


def lock_of(run_dir, pid: int, host: str | None = None):
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / LOCK_FILE).write_text(json.dumps({"pid": pid, "host": host or socket.gethostname(), "since": "then"}))


def test_a_live_second_writer_is_refused_in_one_line_naming_the_holder(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        lock_of(tmp_path, holder.pid)
        with pytest.raises(RunDirBusy, match=rf"^run dir {tmp_path} is being written by pid {holder.pid} on this host"):
            RunLock(tmp_path).acquire()
        assert json.loads((tmp_path / LOCK_FILE).read_text())["pid"] == holder.pid  # left as it was
        lock_of(tmp_path, holder.pid, host="elsewhere")
        with pytest.raises(RunDirBusy, match=rf"pid {holder.pid} on host elsewhere .*; if that run is gone, delete"):
            RunLock(tmp_path).acquire()
    finally:
        holder.kill()
        holder.wait()


def test_a_dead_holders_lock_is_taken_over_with_a_note_and_released_after(tmp_path, caplog):
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    lock_of(tmp_path, gone.pid)
    lock = RunLock(tmp_path).acquire()
    assert json.loads((tmp_path / LOCK_FILE).read_text())["pid"] == os.getpid()
    assert f"taking over the lock of pid {gone.pid}, which no longer runs" in caplog.text
    assert RunLock(tmp_path).acquire().held  # this process again (a later Trainer of the same run)
    lock.release()
    assert not (tmp_path / LOCK_FILE).exists()


SLOW_TINY = [
    "train.total_frames=8192",
    "agent.init_random_frames=256",
    "train.validation_every_frames=0",
    "train.validation_episodes=4",
    "train.checkpoint_every_frames=1024",
    "train.progress_bar=false",
    "train.log_every_batches=1",
    "env.num_envs=4",
    "train.frames_per_batch=128",
    "agent.buffer_size=4096",
    "agent.batch_size=16",
    "agent.updates_per_batch=8",
    "agent.hidden_sizes=[16]",
    "eval.episodes=4",
    "eval.stop_confidences=[]",
    "recorder=none",
]


def sweep(sweep_dir, cwd) -> subprocess.Popen:
    """The sweep in the background, its output in a file (a pipe nobody reads would block its workers)."""
    command = [sys.executable, "-m", "failsafe_nav.train", "-m", "seed=0,1", *SLOW_TINY, "hydra/launcher=joblib"]
    command += ["hydra.launcher.n_jobs=2", f"hydra.sweep.dir={sweep_dir}"]
    log_path = cwd / f"{sweep_dir.name}.{time.monotonic_ns()}.log"
    with open(log_path, "w") as output:  # the child keeps its own copy of the descriptor
        process = subprocess.Popen(command, cwd=cwd, stdout=output, stderr=subprocess.STDOUT, text=True)
    process.log_path = log_path
    return process


def output_of(process: subprocess.Popen) -> str:
    return process.log_path.read_text()[-3000:]


def workers_of(pid: int) -> list[int]:
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                if f"FAILSAFE_NAV_SWEEP_PID={pid}".encode() in open(f"/proc/{entry}/environ", "rb").read():
                    found.append(int(entry))
            except OSError:
                pass
    return [w for w in found if w != pid]


@pytest.mark.slow
def test_a_sweep_killed_with_9_stops_its_workers_and_its_rerun_logs_like_an_uninterrupted_one(tmp_path):
    reference = sweep(tmp_path / "reference", tmp_path)
    assert reference.wait(timeout=600) == 0, output_of(reference)
    killed = sweep(tmp_path / "killed", tmp_path)
    deadline = time.time() + 300
    while time.time() < deadline and len(list((tmp_path / "killed").rglob("latest.pt"))) < 2:
        time.sleep(0.5)  # both jobs past their first checkpoint
    workers = workers_of(killed.pid)
    assert workers, "the sweep's workers were not found"
    killed.send_signal(signal.SIGKILL)
    killed.wait()
    deadline = time.time() + 120
    while time.time() < deadline and any(os.path.exists(f"/proc/{w}") for w in workers):
        time.sleep(0.5)  # orphaned, each stops after its batch with a checkpoint
    assert not any(os.path.exists(f"/proc/{w}") for w in workers), "orphaned workers still train"
    from failsafe_nav.training.checkpoint import load_checkpoint

    for seed in ("seed=0", "seed=1"):  # they stopped early, with a checkpoint, not at the end of training
        job = job_dir(tmp_path / "killed", seed)
        assert not (job / "metrics.json").exists()
        assert load_checkpoint(job / "checkpoints" / "latest.pt")["frames"] < 8192
    rerun = sweep(tmp_path / "killed", tmp_path)
    assert rerun.wait(timeout=600) == 0, output_of(rerun)
    for seed in ("seed=0", "seed=1"):
        logs = read_logs(job_dir(tmp_path / "killed", seed))
        assert len(logs["train/episode_return.csv"].splitlines()) == 8192 // 128  # every batch logged once
        assert logs == read_logs(job_dir(tmp_path / "reference", seed))
        assert not (job_dir(tmp_path / "killed", seed) / LOCK_FILE).exists()
