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
import shutil
import sys
import traceback
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.errors import InstantiationException
from hydra.types import RunMode

from failsafe_nav.config import ConfigError, validate
from failsafe_nav.config.overrides import check_renamed_keys
from failsafe_nav.config.schema import register_all
from failsafe_nav.sim.maps.file import MapFileError

ERROR_FILE = "error.txt"
EXIT_USAGE = 2


USER_ERRORS = (ConfigError, MapFileError)


def check_writable(folder: str | Path, key: str = "hydra.run.dir") -> None:
    """Fail before any work when ``folder`` cannot hold the run's outputs; leaves nothing behind."""
    folder = Path(folder).absolute()
    existing = next((p for p in (folder, *folder.parents) if p.exists()), None)
    if existing is None or not existing.is_dir():
        raise ConfigError(
            f"output dir {folder} is not writable ({existing} is not a dir): choose another with {key}=..."
        )
    if not os.access(existing, os.W_OK | os.X_OK) or not can_create_in(existing):
        raise ConfigError(
            f"output dir {folder} is not writable ({existing}: permission denied): choose another with {key}=..."
        )


def can_create_in(folder: Path) -> bool:
    """A folder can be made in ``folder`` (tried and removed at once: ``os.access`` says yes to root
    on file systems that refuse everyone, such as /sys and /proc)."""
    import tempfile

    try:
        os.rmdir(tempfile.mkdtemp(prefix=".failsafe-nav-check-", dir=folder))
    except OSError:
        return False
    return True


def write_crash_report(output_dir: str | Path) -> None:
    """The traceback of the exception being handled, as ``error.txt`` beside the run's log."""
    try:
        (Path(output_dir) / ERROR_FILE).write_text("crash: " + traceback.format_exc())
    except OSError:
        pass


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


def remove_unused_run_dir(output_dir: str | Path) -> None:
    """Delete a single run's dir (and the parents it leaves empty, below the working directory) when
    it holds only what Hydra wrote before the run failed (``.hydra/``, the log): no husks."""
    folder = Path(output_dir).absolute()
    # a lock file counts: another writer's run is never removed (this run releases its own first)
    if not folder.is_dir() or any(p.name != ".hydra" and p.suffix != ".log" for p in folder.iterdir()):
        return
    shutil.rmtree(folder, ignore_errors=True)
    cwd = Path.cwd()
    for parent in folder.parents:
        if cwd not in parent.parents:  # never the working directory or anything above it
            break
        try:
            parent.rmdir()  # only when empty
        except OSError:
            break


def report_user_error(err: Exception, hydra_cfg, output_dir: str):
    """One line for a user error: single run exit 2; multirun ``error.txt`` and a failed return."""
    if os.environ.get("FAILSAFE_NAV_DEBUG"):
        raise err
    kind = "map file error" if isinstance(err, MapFileError) else "config error"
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


SUMMARY_OUTPUTS = (
    "metrics.json",
    "episodes.csv",
    "trajectories.npz",
    "stop_rules.png",
    "recordings",
    "eval_under",
    "checkpoints",
    "logs",
)


def written_outputs(output_dir: str | Path) -> list[str]:
    """The run's main outputs that exist (folders with a trailing ``/``; empty folders left out)."""
    found = []
    for name in SUMMARY_OUTPUTS:
        path = Path(output_dir) / name
        if path.is_file():
            found.append(name)
        elif path.is_dir() and any(path.iterdir()):
            found.append(name + "/")
    return found


MAP_SELECTORS = ("map", "experiment")


def map_path_hint(args: list[str]) -> str | None:
    """A hint for ``map.path=...`` given without ``map=file`` (Hydra would only say the key is not
    in the default map's schema)."""
    from failsafe_nav.config.overrides import override_key

    try:
        keys = {override_key(a) for a in args if "=" in a}
    except ConfigError:
        return None  # Hydra reports the malformed override itself
    if "map.path" in keys and not keys & set(MAP_SELECTORS):
        return "config error: map.path needs map=file (the default map is generated, it reads no file): add map=file"
    return None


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


def hydra_main(config_name: str):
    """``@hydra.main`` on the shipped configs (``failsafe_nav/conf``) plus :func:`hydra_task`; the
    result is a ``main()`` for ``python -m`` and for the console scripts."""

    def decorate(task):
        hydra_entry = hydra.main(config_path="conf", config_name=config_name, version_base="1.3")(hydra_task(task))

        @functools.wraps(task)
        def main():
            try:
                overrides = command_line_overrides(sys.argv[1:])
                hint = map_path_hint(overrides)
                check_renamed_keys(overrides)
            except ConfigError as err:
                hint = f"config error: {err}"
            if hint:
                print(hint, file=sys.stderr)
                sys.exit(EXIT_USAGE)
            register_all()
            return hydra_entry()

        return main

    return decorate
