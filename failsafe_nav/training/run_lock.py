"""One writer per run dir: a lock file naming its holder (PID, host, since when).

``train``/``resume`` take it on the run dir and ``evaluate`` on its own output dir. A second live
writer is refused in one line naming the holder; a lock whose holder is gone (its PID no longer runs
on this host: a ``kill -9``, a crash) is taken over with a note. The file is created atomically
(``O_CREAT | O_EXCL``), so two writers starting at once cannot both win.
"""

from __future__ import annotations

import atexit
import json
import logging
import os
import socket
import time
from pathlib import Path

from failsafe_nav.arguments import ConfigError

log = logging.getLogger(__name__)

LOCK_FILE = ".failsafe-nav.lock"
# set by a sweep's process for the jobs it spawns (config.cli.OutputDirCheck.on_multirun_start)
SWEEP_PID_ENV = "FAILSAFE_NAV_SWEEP_PID"


class RunDirBusy(ConfigError):
    """Another live process writes this run dir."""


def is_running(pid: int) -> bool:
    """The process ``pid`` exists on this host (a zombie counts as gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    try:  # a killed child not yet reaped by its parent is no writer
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return True


class RunLock:
    """The lock of ``run_dir`` (created if missing). :meth:`acquire` raises :class:`RunDirBusy`
    while another live process holds it; :meth:`release` removes it (also at interpreter exit)."""

    def __init__(self, run_dir: str | Path):
        self.path = Path(run_dir) / LOCK_FILE
        self.held = False

    def holder(self) -> dict | None:
        try:
            return json.loads(self.path.read_text())
        except (OSError, ValueError):
            return None

    def acquire(self) -> RunLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        me = {"pid": os.getpid(), "host": socket.gethostname(), "since": time.strftime("%Y-%m-%d %H:%M:%S")}
        for _ in range(2):
            try:
                descriptor = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                self._clear_stale(me)
                continue
            with os.fdopen(descriptor, "w") as handle:
                json.dump(me, handle)
            self.held = True
            atexit.register(self.release)
            return self
        raise RunDirBusy(f"run dir {self.path.parent} is locked ({self.path}) and the lock could not be taken")

    def _clear_stale(self, me: dict) -> None:
        """Remove a lock this process may take over (its own, or a dead holder's on this host);
        raise :class:`RunDirBusy` naming a live holder."""
        held = self.holder()
        if held is None:  # being written this instant, or unreadable: treat as held
            time.sleep(0.1)
            held = self.holder() or {}
        pid, host = held.get("pid"), held.get("host")
        if pid == me["pid"] and host == me["host"]:
            pass  # this process already writes here (an earlier Trainer of the same run)
        elif host == me["host"] and isinstance(pid, int) and not is_running(pid):
            log.warning("run dir %s: taking over the lock of pid %s, which no longer runs", self.path.parent, pid)
        elif host != me["host"]:
            raise RunDirBusy(
                f"run dir {self.path.parent} is being written by pid {pid} on host {host} (since "
                f"{held.get('since')}); if that run is gone, delete {self.path}"
            )
        else:
            raise RunDirBusy(
                f"run dir {self.path.parent} is being written by pid {pid} on this host (since "
                f"{held.get('since')}): wait for it to finish or stop it, then run again"
            )
        self.path.unlink(missing_ok=True)

    def release(self) -> None:
        if not self.held:
            return
        held = self.holder()
        if held is not None and held.get("pid") == os.getpid():
            self.path.unlink(missing_ok=True)
        self.held = False
        atexit.unregister(self.release)
