"""A run's dir on disk: whether it can be written, what it holds, and what a failure leaves in it
(``error.txt``), for the entry points, the Hydra callbacks and the sweep summary. The run lock is
:mod:`failsafe_nav.training.run_lock`."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import traceback
from pathlib import Path

from failsafe_nav.arguments import ConfigError

ERROR_FILE = "error.txt"

MAX_DIRNAME = 180  # characters; file systems allow 255 per path component


def sweep_subdir(override_dirname: str, max_length: int = MAX_DIRNAME) -> str:
    """A multirun job's dir name: its overrides (``key=value,...``), shortened when too long for
    the file system to whole leading overrides plus a hash of all of them, so names stay unique."""
    if len(override_dirname) <= max_length:
        return override_dirname or "default"
    digest = hashlib.sha1(override_dirname.encode()).hexdigest()[:10]
    kept = ""
    for item in override_dirname.split(","):
        if len(kept) + len(item) + 1 > max_length - len(digest) - 5:
            break
        kept += item + ","
    return f"{kept}...,{digest}"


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


SUMMARY_OUTPUTS = (
    "metrics.json",
    "episodes.csv",
    "trajectories.npz",
    "stop_rules.png",
    "recordings",
    "references",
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


# a sweep's record of its failed jobs (one file per job number), cleared when the sweep starts: the
# jobs of this launch, not the error.txt of an earlier one, and also those whose dir is not theirs
# to write (a dir holding another run keeps no error.txt of the job refused there)
FAILED_JOBS_DIR = ".failed_jobs"


def clear_failed_jobs(sweep_dir: str | Path) -> None:
    """Forget the failures of an earlier launch of the sweep in ``sweep_dir``."""
    shutil.rmtree(Path(sweep_dir) / FAILED_JOBS_DIR, ignore_errors=True)


def record_failed_job(sweep_dir: str | Path, job_number: int, job_dir: str | Path, message: str) -> None:
    """Note that job ``job_number`` of this launch failed in ``job_dir`` with ``message``."""
    folder = Path(sweep_dir) / FAILED_JOBS_DIR
    try:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / f"{job_number}.json").write_text(json.dumps({"job_dir": str(job_dir), "message": message}))
    except OSError:
        pass  # an unwritable sweep dir: the job printed its failure already


def failed_jobs(sweep_dir: str | Path) -> dict[Path, str]:
    """Job dir -> error message for every failed job of the sweep's latest launch in ``sweep_dir``."""
    records = sorted((Path(sweep_dir) / FAILED_JOBS_DIR).glob("*.json"), key=lambda p: int(p.stem))
    found = {}
    for path in records:
        record = json.loads(path.read_text())
        found[Path(record["job_dir"])] = record["message"].strip()
    return found
