"""The Hydra app every entry point shares: validation up front, one-line errors, and the callbacks.

A bad value, a bad map file or a missing checkpoint prints one line naming the key or the file and
exits with status 2, before any work starts (a single run's config is validated before Hydra
creates its output dir: :class:`OutputDirCheck`); ``FAILSAFE_NAV_DEBUG=1`` shows the traceback too.
A crash leaves ``error.txt`` (the traceback) beside the run's log. In a multirun the failing job
writes its message to ``error.txt`` in its own dir (not in a dir that holds another run) and to the
sweep's record of this launch, and returns, so the other jobs still run; :class:`SweepSummary` lists
the failures at the end and makes the sweep exit non-zero. A job started again drops its old
``error.txt``.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import os
import sys
import textwrap
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.errors import InstantiationException
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf, open_dict

from failsafe_nav import run_dirs
from failsafe_nav.arguments import ConfigError
from failsafe_nav.config.overrides import check_command_overrides
from failsafe_nav.config.schema import register_all
from failsafe_nav.config.validate import validate

# a user's mistake (a ConfigError, or one of its kinds with its own label: a map file's
# MapFileError, a checkpoint's CheckpointError) prints one line and exits with this status
EXIT_USAGE = 2


def hydra_task(task):
    """Wrap a ``task(cfg, output_dir)`` for ``@hydra.main``: validate, check the output dir, and turn
    user errors into one line (single run: exit 2; multirun: ``error.txt`` and a failed return)."""

    @functools.wraps(task)
    def run(cfg):
        hydra_cfg = HydraConfig.get()
        output_dir = hydra_cfg.runtime.output_dir
        if hydra_cfg.mode == RunMode.MULTIRUN:  # a new attempt at this job: its earlier failure is gone
            with contextlib.suppress(OSError):
                (Path(output_dir) / run_dirs.ERROR_FILE).unlink(missing_ok=True)
        try:
            validate(cfg)
            run_dirs.check_writable(output_dir)
            return task(cfg, output_dir)
        except Exception as err:
            user_error = err.__cause__ if isinstance(err, InstantiationException) else err  # raised by a _target_
            if isinstance(user_error, ConfigError):
                return report_user_error(user_error, hydra_cfg, output_dir)
            run_dirs.write_crash_report(output_dir)
            if hydra_cfg.mode == RunMode.MULTIRUN:
                run_dirs.record_failed_job(hydra_cfg.sweep.dir, hydra_cfg.job.num, output_dir, f"crash: {err!r}")
            raise

    return run


def user_error_line(err: Exception) -> str:
    """``config error: ...``, or the error's own ``label`` (``map file error``, ``checkpoint error``)."""
    return f"{getattr(err, 'label', 'config error')}: {err}"


def report_user_error(err: Exception, hydra_cfg, output_dir: str):
    """One line for a user error: single run exit 2; multirun ``error.txt`` and a failed return."""
    if os.environ.get("FAILSAFE_NAV_DEBUG"):
        raise err
    message = user_error_line(err)
    if hydra_cfg.mode == RunMode.MULTIRUN:
        print(f"job {hydra_cfg.job.num} ({hydra_cfg.job.override_dirname}) failed: {message}", file=sys.stderr)
        # an unwritable job dir: the message is printed anyway; a dir holding another run
        # (training/resume.AnotherRun) is left as it is
        with contextlib.suppress(OSError):
            if not getattr(err, "writes_nothing", False):
                (Path(output_dir) / run_dirs.ERROR_FILE).write_text(message + "\n")
        run_dirs.record_failed_job(hydra_cfg.sweep.dir, hydra_cfg.job.num, output_dir, message)
        return {"error": message}
    print(message, file=sys.stderr)
    run_dirs.remove_unused_run_dir(output_dir)
    sys.exit(EXIT_USAGE)


def exit_on_user_error(check, *args):
    """``check(*args)``; a user error prints its one line and exits with status 2."""
    try:
        return check(*args)
    except ConfigError as err:
        if os.environ.get("FAILSAFE_NAV_DEBUG"):
            raise
        print(user_error_line(err), file=sys.stderr)
        sys.exit(EXIT_USAGE)


def command_line_overrides(argv: list[str]) -> list[str]:
    """The overrides in ``argv``, read by Hydra's own argument parser: every Hydra flag in both forms
    (``--cfg job``, ``-c job``, ``--info defaults``, ``-cd DIR``, ``--config-dir=DIR``...) keeps its value.
    A flag without its value raises :class:`ConfigError` in one line."""
    from hydra._internal.utils import get_args_parser  # the parser @hydra.main itself uses

    parser = get_args_parser()

    def refuse(message: str):
        raise ConfigError(f"{message} (see --help)")

    parser.error = refuse  # argparse would print its usage and exit: one line instead
    args, rest = parser.parse_known_args(argv)
    return [*args.overrides, *(a for a in rest if not a.startswith("-"))]  # overrides after a flag too


def one_line_composition_errors(report):
    """Hydra's ``run_and_report`` with a composition error (a wrong type for a typed key, a missing
    option) given as one line and exit 2, like every other config error, where Hydra prints several
    and exits 1. Hydra has no hook between composing and reporting, hence the wrapper."""
    from hydra.errors import ConfigCompositionException, MissingConfigException

    def run_and_report(func):
        def composed():
            try:
                return func()
            except (ConfigCompositionException, MissingConfigException) as err:
                if os.environ.get("FAILSAFE_NAV_DEBUG") or os.environ.get("HYDRA_FULL_ERROR"):
                    raise
                text = str(err).removeprefix("Error merging override ").split("Config search path")[0]
                head, _, options = text.partition("Available options in ")
                message = " ".join(head.split()).split(". To append")[0]  # a closed section refuses + too
                if options:  # a missing option: name the group's options, comma separated
                    group, _, names = options.partition(":")
                    message += f" (options in {group}: {', '.join(names.split())})"
                if err.__cause__:
                    message += f": {str(err.__cause__).splitlines()[0]}"
                if "hydra/launcher" in message:  # submitit is an optional plugin (joblib ships with the package)
                    message += " (the submitit launchers: pip install 'failsafe-nav[launchers]')"
                print(f"config error: {message}", file=sys.stderr)
                sys.exit(EXIT_USAGE)

        return report(composed)

    return run_and_report


def one_repository_per_search_path():
    """Hydra's ``ConfigLoaderImpl.get_group_options`` building one config repository per config and
    overrides, where Hydra builds one for every call: each is a deep copy of every stored schema, and
    ``--help`` (and a Tab press) lists the groups with over 200 calls (10-20 s on 2 cores)."""
    from hydra.core.object_type import ObjectType

    repositories = {}

    def get_group_options(self, group_name, results_filter=ObjectType.CONFIG, config_name=None, overrides=None):
        key = (id(self), config_name, tuple(overrides or ()))
        if key not in repositories:
            repositories[key] = self._parse_overrides_and_create_caching_repo(config_name, list(overrides or ()))[1]
        return repositories[key].get_group_options(group_name, results_filter)

    return get_group_options


def hydra_main(config_name: str):
    """``@hydra.main`` on the shipped configs (``failsafe_nav/conf``) plus :func:`hydra_task`; the
    result is a ``main()`` for ``python -m`` and for the console scripts."""

    def decorate(task):
        hydra_entry = hydra.main(config_path="conf", config_name=config_name, version_base="1.3")(hydra_task(task))

        @functools.wraps(task)
        def main():
            exit_on_user_error(lambda: check_command_overrides(command_line_overrides(sys.argv[1:])))
            register_all()
            import hydra._internal.utils as hydra_internal
            from hydra._internal.config_loader_impl import ConfigLoaderImpl

            report, group_options = hydra_internal.run_and_report, ConfigLoaderImpl.get_group_options
            hydra_internal.run_and_report = one_line_composition_errors(report)
            ConfigLoaderImpl.get_group_options = one_repository_per_search_path()
            try:
                return hydra_entry()
            finally:
                hydra_internal.run_and_report, ConfigLoaderImpl.get_group_options = report, group_options

        return main

    return decorate


def help_groups() -> str:
    """Every config group with its options, one per line, as Hydra's ``$APP_CONFIG_GROUPS`` lists them,
    without the schema entries, for ``--help``: with the options of the command's own
    ``hydra.searchpath`` (Hydra's listing reads only the search path it started with)."""
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.object_type import ObjectType

    loader = GlobalHydra.instance().hydra.config_loader
    hydra_cfg = HydraConfig.get()
    job, overrides = hydra_cfg.job, [*hydra_cfg.overrides.hydra, *hydra_cfg.overrides.task]

    def options(group: str, kind) -> list[str]:
        return loader.get_group_options(group, kind, config_name=job.config_name, overrides=overrides)

    def groups(parent: str = ""):
        for name in options(parent, ObjectType.GROUP):
            group = f"{parent}/{name}" if parent else name
            if group.split("/")[0] in ("hydra", "schema"):
                continue
            if options(group, ObjectType.CONFIG):
                yield group
            yield from groups(group)

    lines = [f"{group}: {', '.join(sorted(options(group, ObjectType.CONFIG)))}" for group in sorted(groups())]
    return textwrap.indent("\n".join(lines), "  ")


def register_resolvers() -> None:
    """The resolvers the configs use: ``help_groups`` (``--help``), ``sweep_subdir`` (a sweep job's dir)."""
    for name, resolver in (("help_groups", help_groups), ("sweep_subdir", run_dirs.sweep_subdir)):
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, resolver)


class OutputDirCheck(Callback):
    """Before Hydra creates the run (or sweep) dir: fail with one line if the config is invalid
    (single run) or the dir cannot be written, so a failed start leaves no dir behind."""

    def on_run_start(self, config: DictConfig, **kwargs) -> None:
        task_config = copy.deepcopy(config)  # typed like the task's (a masked copy drops the root's schema)
        with open_dict(task_config):
            del task_config["hydra"]
        exit_on_user_error(validate, task_config)
        exit_on_user_error(run_dirs.check_writable, config.hydra.run.dir, "hydra.run.dir")

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        exit_on_user_error(run_dirs.check_writable, config.hydra.sweep.dir, "hydra.sweep.dir")
        run_dirs.clear_failed_jobs(config.hydra.sweep.dir)  # SweepSummary lists this launch's failures
        # the jobs a launcher spawns (joblib) stop when this process dies (Trainer.orphaned)
        os.environ["FAILSAFE_NAV_SWEEP_PID"] = str(os.getpid())
        threads = threads_per_parallel_job(config.hydra.launcher)
        if threads is not None:  # pipeline.set_torch_threads caps train.num_threads by it
            os.environ.setdefault("OMP_NUM_THREADS", str(threads))


def threads_per_parallel_job(launcher: DictConfig, cpus: int | None = None) -> int | None:
    """The torch threads each job of a joblib sweep may take: the machine's CPUs shared among its
    ``n_jobs`` parallel jobs (-1 or null: one per CPU), at least one; None for a launcher that runs
    one job at a time. Two jobs of two threads each on two cores run the learner several times slower
    than one thread each (OpenMP threads spin for a core the other job holds)."""
    if "joblib" not in str(launcher.get("_target_", "")):
        return None
    cpus = cpus or len(os.sched_getaffinity(0))
    jobs = launcher.get("n_jobs")
    parallel = cpus if jobs is None or jobs < 1 else jobs
    return max(1, cpus // parallel)


class SweepSummary(Callback):
    """At the end of a multirun, list the failed jobs and exit with status 2 if there were any."""

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        failed = run_dirs.failed_jobs(config.hydra.sweep.dir)
        if not failed:
            return
        print(f"{len(failed)} job(s) of the sweep failed (the others finished):", file=sys.stderr)
        for job_dir, message in failed.items():
            print(f"  {job_dir}: {message}", file=sys.stderr)
        sys.exit(EXIT_USAGE)
