"""Keeping a resumed run's CSV log continuous."""

from __future__ import annotations

from pathlib import Path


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
