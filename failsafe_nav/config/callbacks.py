"""Hydra callbacks: an invalid config or an unwritable output dir fails in one line before any dir
exists; a sweep reports its failed jobs."""

from __future__ import annotations

import copy
import os
import sys
from pathlib import Path

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, open_dict

from failsafe_nav.config import ConfigError, validate
from failsafe_nav.config.cli import ERROR_FILE, EXIT_USAGE, check_writable


def failed_jobs(sweep_dir: str | Path) -> dict[Path, str]:
    """Job dir -> error message for every job below ``sweep_dir`` that left an ``error.txt``."""
    return {path.parent: path.read_text().strip() for path in sorted(Path(sweep_dir).rglob(ERROR_FILE))}


def _require_writable(folder: str, key: str) -> None:
    try:
        check_writable(folder, key)
    except ConfigError as err:
        print(f"config error: {err}", file=sys.stderr)
        sys.exit(EXIT_USAGE)


def _validate_before_run(config: DictConfig) -> None:
    from failsafe_nav.config.cli import USER_ERRORS

    task_config = copy.deepcopy(config)
    with open_dict(task_config):
        del task_config["hydra"]
    try:
        validate(task_config)
    except USER_ERRORS as err:
        if os.environ.get("FAILSAFE_NAV_DEBUG"):
            raise
        print(f"config error: {err}", file=sys.stderr)
        sys.exit(EXIT_USAGE)


class OutputDirCheck(Callback):
    """Before Hydra creates the run (or sweep) dir: fail with one line if the config is invalid
    (single run) or the dir cannot be written, so a failed start leaves no dir behind."""

    def on_run_start(self, config: DictConfig, **kwargs) -> None:
        _validate_before_run(config)
        _require_writable(config.hydra.run.dir, "hydra.run.dir")

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        _require_writable(config.hydra.sweep.dir, "hydra.sweep.dir")
        # the jobs a launcher spawns (joblib) stop when this process dies (Trainer.orphaned)
        os.environ["FAILSAFE_NAV_SWEEP_PID"] = str(os.getpid())


class SweepSummary(Callback):
    """At the end of a multirun, list the failed jobs and exit with status 2 if there were any."""

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        failed = failed_jobs(config.hydra.sweep.dir)
        if not failed:
            return
        print(f"{len(failed)} job(s) of the sweep failed (the others finished):", file=sys.stderr)
        for job_dir, message in failed.items():
            print(f"  {job_dir}: {message}", file=sys.stderr)
        sys.exit(EXIT_USAGE)
