"""Hydra callbacks: an invalid config or an unwritable output dir fails in one line before any dir
exists; a sweep reports its failed jobs."""

from __future__ import annotations

import copy
import os
import sys

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, open_dict

from failsafe_nav.config import validate
from failsafe_nav.config.cli import EXIT_USAGE, exit_on_user_error
from failsafe_nav.run_dirs import check_writable, failed_jobs


def _task_config(config: DictConfig) -> DictConfig:
    task_config = copy.deepcopy(config)
    with open_dict(task_config):
        del task_config["hydra"]
    return task_config


class OutputDirCheck(Callback):
    """Before Hydra creates the run (or sweep) dir: fail with one line if the config is invalid
    (single run) or the dir cannot be written, so a failed start leaves no dir behind."""

    def on_run_start(self, config: DictConfig, **kwargs) -> None:
        exit_on_user_error(lambda: validate(_task_config(config)))
        exit_on_user_error(check_writable, config.hydra.run.dir, "hydra.run.dir")

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        exit_on_user_error(check_writable, config.hydra.sweep.dir, "hydra.sweep.dir")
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
