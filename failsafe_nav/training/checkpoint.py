"""Checkpoints: written atomically, found from a run dir or a file."""

from __future__ import annotations

import os
from pathlib import Path

import torch

LATEST = "latest.pt"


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


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint file, or a run dir's latest checkpoint."""
    path = Path(path)
    if path.is_dir():
        candidate = checkpoint_dir(path) / LATEST
        if not candidate.is_file():
            raise FileNotFoundError(f"no checkpoint in run dir {path} (expected {candidate})")
        return candidate
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    return path


def load_checkpoint(path: str | Path, device="cpu") -> dict:
    return torch.load(resolve_checkpoint(path), map_location=device, weights_only=False)
