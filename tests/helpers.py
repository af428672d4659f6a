"""Helpers the test modules share: tiny training runs, the command line, run logs."""

import contextlib
import importlib
import io
import os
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
        "agent.updates_per_batch=8",
        "train.num_threads=1",  # two pytest-xdist workers on two cores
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


HYDRA_MODULES_THAT_CONFIGURE_LOGGING = (
    "hydra.main",
    "hydra.core.utils",
    "hydra._internal.hydra",
    "hydra._internal.core_plugins.basic_launcher",
)


def run_main(module: str, *args: str, cwd=None) -> subprocess.CompletedProcess:
    """``python -m module args`` in this process: the command's ``main()`` with ``sys.argv`` set, its
    output captured and its exit status returned as :func:`run_cli` does. For the commands that stop
    before any work (bad input, Hydra's flags): a fresh interpreter spends about 5 s importing torch
    and TorchRL for each; the console scripts themselves are run as subprocesses elsewhere."""
    from unittest import mock

    from hydra.core.global_hydra import GlobalHydra

    stdout, stderr, returncode = io.StringIO(), io.StringIO(), 0
    argv, cwd_before = sys.argv, os.getcwd()
    GlobalHydra.instance().clear()
    # Hydra's logging set-up (logging.config.dictConfig) would close the test runner's own log handlers
    no_logging_setup = [mock.patch(f"{m}.configure_log") for m in HYDRA_MODULES_THAT_CONFIGURE_LOGGING]
    try:
        os.chdir(cwd or cwd_before)
        sys.argv = [module, *args]
        with contextlib.ExitStack() as patches, contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            for patch in no_logging_setup:
                patches.enter_context(patch)
            try:
                importlib.import_module(module).main()
            except SystemExit as exit_:
                if isinstance(exit_.code, str):  # as the interpreter does: the message, status 1
                    print(exit_.code, file=sys.stderr)
                returncode = exit_.code if isinstance(exit_.code, int) else int(exit_.code is not None)
    finally:
        sys.argv = argv
        os.chdir(cwd_before)
        GlobalHydra.instance().clear()
    return subprocess.CompletedProcess([module, *args], returncode, stdout.getvalue(), stderr.getvalue())


def read_logs(run_dir) -> dict[str, str]:
    scalars = run_dir / "logs" / "train" / "scalars"
    return {
        str(p.relative_to(scalars)): p.read_text()
        for p in sorted(scalars.rglob("*.csv"))
        if p.name != "frames_per_s.csv"
    }
