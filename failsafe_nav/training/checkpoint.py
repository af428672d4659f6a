"""Checkpoints: written atomically, found from a run dir or a file."""

from __future__ import annotations

import os
from pathlib import Path

import torch

from failsafe_nav.config.checks import ConfigError

LATEST = "latest.pt"
BEST = "best.pt"


class CheckpointError(ConfigError):
    """A checkpoint that is missing, unreadable, or does not fit the configured run."""


def checkpoint_dir(run_dir: str | Path) -> Path:
    return Path(run_dir) / "checkpoints"


def save_checkpoint(state: dict, run_dir: str | Path, name: str = LATEST) -> Path:
    """Write ``state`` to ``run_dir/checkpoints/name`` via a temporary file and an atomic rename,
    so a kill during the save never leaves a corrupt checkpoint behind."""
    folder = checkpoint_dir(run_dir)
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / name
    partial = target.with_suffix(target.suffix + ".partial")
    torch.save(state, partial)
    os.replace(partial, target)
    return target


def resolve_checkpoint(path: str | Path, prefer: str = LATEST) -> Path:
    """A checkpoint file, or a run dir's ``prefer`` checkpoint (falling back to the latest)."""
    path = Path(path)
    if path.is_dir():
        for name in dict.fromkeys((prefer, LATEST)):
            candidate = checkpoint_dir(path) / name
            if candidate.is_file():
                return candidate
        raise FileNotFoundError(f"no checkpoint in run dir {path} (expected {checkpoint_dir(path) / LATEST})")
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    return path


def load_checkpoint(path: str | Path, device="cpu", prefer: str = LATEST) -> dict:
    return torch.load(resolve_checkpoint(path, prefer), map_location=device, weights_only=False)
