"""What every Hydra entry point shares: validation up front and one-line errors.

A bad value, a bad map file or a missing checkpoint prints one line naming the key or the file and
exits with status 2, before any work starts; ``FAILSAFE_NAV_DEBUG=1`` shows the traceback too.
In a multirun the failing job writes its message to ``error.txt`` in its own dir and returns, so
the other jobs still run; :class:`failsafe_nav.callbacks.SweepSummary` lists the failures at the end
and makes the sweep exit non-zero.
"""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from hydra.errors import InstantiationException
from hydra.types import RunMode

from failsafe_nav.config import ConfigError, validate
from failsafe_nav.sim.maps.file import MapFileError

ERROR_FILE = "error.txt"
EXIT_USAGE = 2


USER_ERRORS = (ConfigError, MapFileError)


def check_writable(folder: str | Path, key: str = "hydra.run.dir") -> None:
    """Fail before any work when ``folder`` cannot hold the run's outputs."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise ConfigError(f"output dir {folder} is not writable ({err.strerror}): choose another with {key}=...") from None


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
            if os.environ.get("FAILSAFE_NAV_DEBUG"):
                raise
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
            sys.exit(EXIT_USAGE)

    return run
