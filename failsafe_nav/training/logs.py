"""Keeping a resumed run's CSV log continuous, and the console logs readable in a file."""

from __future__ import annotations

import logging
from pathlib import Path

PLAIN_FORMAT = "%(asctime)s [%(name)s][%(levelname)s] %(message)s"


def plain_console_logs(logger_name: str = "torchrl") -> int:
    """TorchRL's console handler writes ANSI colour codes; where its stream is not a terminal (a
    sweep job's log, ``> run.log``) give it a plain formatter with the same fields. Returns how many
    handlers were changed."""
    changed = 0
    for handler in logging.getLogger(logger_name).handlers:
        stream = getattr(handler, "stream", None)
        if stream is not None and not (hasattr(stream, "isatty") and stream.isatty()):
            handler.setFormatter(logging.Formatter(PLAIN_FORMAT))
            changed += 1
    return changed


def truncate_csv_logs(log_dir: str | Path, frames: int) -> int:
    """Drop the rows logged after ``frames`` (written after the checkpoint being resumed) from
    every ``step,value`` CSV file below ``log_dir``, so the resumed run continues the log instead
    of repeating steps. Returns how many rows were dropped."""
    dropped = 0
    for path in Path(log_dir).rglob("*.csv"):
        lines = path.read_text().splitlines()
        kept = [line for line in lines if line and float(line.split(",", 1)[0]) <= frames]
        if len(kept) != len(lines):
            dropped += len(lines) - len(kept)
            path.write_text("".join(line + "\n" for line in kept))
    return dropped
