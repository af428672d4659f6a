"""What every Hydra entry point shares: validation up front and one-line errors.

A bad value, a bad map file or a missing checkpoint prints one line naming the key or the file and
exits with status 2, before any work starts (a single run's config is validated before Hydra
creates its output dir: :class:`failsafe_nav.config.callbacks.OutputDirCheck`); ``FAILSAFE_NAV_DEBUG=1``
shows the traceback too. A crash leaves ``error.txt`` (the traceback) beside the run's log.
In a multirun the failing job writes its message to ``error.txt`` in its own dir and returns, so
the other jobs still run; :class:`failsafe_nav.config.callbacks.SweepSummary` lists the failures at the end
and makes the sweep exit non-zero.
"""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.errors import InstantiationException
from hydra.types import RunMode

from failsafe_nav.config import ConfigError, validate
from failsafe_nav.config.overrides import check_renamed_keys
from failsafe_nav.config.schema import register_all
from failsafe_nav.run_dirs import ERROR_FILE, check_writable, remove_unused_run_dir, write_crash_report
from failsafe_nav.sim.maps.file import MapFileError

EXIT_USAGE = 2


USER_ERRORS = (ConfigError, MapFileError)


def hydra_task(task):
    """Wrap a ``task(cfg, output_dir)`` for ``@hydra.main``: validate, check the output dir, and turn
    user errors into one line (single run: exit 2; multirun: ``error.txt`` and a failed return)."""

    @functools.wraps(task)
    def run(cfg):
        hydra_cfg = HydraConfig.get()
        output_dir = hydra_cfg.runtime.output_dir
        try:
            try:
                validate(cfg)
                check_writable(output_dir)
                return task(cfg, output_dir)
            except InstantiationException as err:  # a user error raised by a config's _target_
                if isinstance(err.__cause__, USER_ERRORS):
                    raise err.__cause__ from None
                raise
        except USER_ERRORS as err:
            return report_user_error(err, hydra_cfg, output_dir)
        except Exception:
            write_crash_report(output_dir)
            raise

    return run


def report_user_error(err: Exception, hydra_cfg, output_dir: str):
    """One line for a user error: single run exit 2; multirun ``error.txt`` and a failed return."""
    if os.environ.get("FAILSAFE_NAV_DEBUG"):
        raise err
    kind = "map file error" if isinstance(err, MapFileError) else getattr(err, "label", "config error")
    message = f"{kind}: {err}"
    if hydra_cfg.mode == RunMode.MULTIRUN:
        print(f"job {hydra_cfg.job.num} ({hydra_cfg.job.override_dirname}) failed: {message}", file=sys.stderr)
        try:
            (Path(output_dir) / ERROR_FILE).write_text(message + "\n")
        except OSError:
            pass
        return {"error": message}
    print(message, file=sys.stderr)
    remove_unused_run_dir(output_dir)
    sys.exit(EXIT_USAGE)


def exit_on_user_error(check, *args):
    """``check(*args)``; a user error prints its one line and exits with status 2."""
    try:
        return check(*args)
    except USER_ERRORS as err:
        if os.environ.get("FAILSAFE_NAV_DEBUG"):
            raise
        print(f"config error: {err}", file=sys.stderr)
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
                print(f"config error: {message}", file=sys.stderr)
                sys.exit(EXIT_USAGE)

        return report(composed)

    return run_and_report


def hydra_main(config_name: str):
    """``@hydra.main`` on the shipped configs (``failsafe_nav/conf``) plus :func:`hydra_task`; the
    result is a ``main()`` for ``python -m`` and for the console scripts."""

    def decorate(task):
        hydra_entry = hydra.main(config_path="conf", config_name=config_name, version_base="1.3")(hydra_task(task))

        @functools.wraps(task)
        def main():
            exit_on_user_error(lambda: check_renamed_keys(command_line_overrides(sys.argv[1:])))
            register_all()
            import hydra._internal.utils as hydra_internal

            report = hydra_internal.run_and_report
            hydra_internal.run_and_report = one_line_composition_errors(report)
            try:
                return hydra_entry()
            finally:
                hydra_internal.run_and_report = report

        return main

    return decorate
