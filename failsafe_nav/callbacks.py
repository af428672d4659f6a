"""Hydra callbacks: an unwritable output dir fails in one line; a sweep reports its failed jobs."""

from __future__ import annotations

import sys
from pathlib import Path

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from failsafe_nav.cli import ERROR_FILE, EXIT_USAGE, check_writable
from failsafe_nav.config import ConfigError


def failed_jobs(sweep_dir: str | Path) -> dict[Path, str]:
    """Job dir -> error message for every job below ``sweep_dir`` that left an ``error.txt``."""
    return {path.parent: path.read_text().strip() for path in sorted(Path(sweep_dir).rglob(ERROR_FILE))}


def _require_writable(folder: str, key: str) -> None:
    try:
        check_writable(folder, key)
    except ConfigError as err:
        print(f"config error: {err}", file=sys.stderr)
        sys.exit(EXIT_USAGE)


class OutputDirCheck(Callback):
    """Before Hydra creates the run (or sweep) dir: fail with one line if it cannot be written."""

    def on_run_start(self, config: DictConfig, **kwargs) -> None:
        _require_writable(config.hydra.run.dir, "hydra.run.dir")

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        _require_writable(config.hydra.sweep.dir, "hydra.sweep.dir")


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
