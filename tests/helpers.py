"""Helpers the test modules share: tiny training runs, the command line, run logs."""

import subprocess
import sys


def quiet_overrides(tmp_path, *extra):
    """Overrides for tiny training runs that write into ``tmp_path``."""
    return [
        "train.total_frames=2048",
        "train.frames_per_batch=256",
        "agent.init_random_frames=512",
        "train.validation_episodes=8",
        "train.validation_every_frames=0",
        "train.checkpoint_every_frames=1024",
        "train.progress_bar=false",
        "train.log_every_batches=2",
        "env.num_envs=8",
        "agent.hidden_sizes=[32,32]",
        "agent.buffer_size=4096",
        "agent.batch_size=32",
        "eval.episodes=8",
        "eval.trace_episodes=2",
        "recorder.episodes=2",
        *extra,
    ]


def run_cli(module: str, *args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def read_logs(run_dir) -> dict[str, str]:
    scalars = run_dir / "logs" / "train" / "scalars"
    return {
        str(p.relative_to(scalars)): p.read_text()
        for p in sorted(scalars.rglob("*.csv"))
        if p.name != "frames_per_s.csv"
    }
