"""A Hydra callback that reports the jobs of a multirun that failed on a user error."""

from __future__ import annotations

import sys
from pathlib import Path

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from failsafe_nav.cli import ERROR_FILE, EXIT_USAGE


def failed_jobs(sweep_dir: str | Path) -> dict[Path, str]:
    """Job dir -> error message for every job below ``sweep_dir`` that left an ``error.txt``."""
    return {path.parent: path.read_text().strip() for path in sorted(Path(sweep_dir).rglob(ERROR_FILE))}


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
