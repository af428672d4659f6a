"""Checkpoints: written atomically, found from a run dir or a file."""

from __future__ import annotations

import os
from pathlib import Path

import torch

from failsafe_nav.config.checks import ConfigError

LATEST = "latest.pt"
BEST = "best.pt"
# what a checkpoint's layout is; resume reads this format only (2: packed replay buffer, writer
# state through its state_dict, torchrl.modules.MLP parameter names for the dueling network)
FORMAT_VERSION = 2
FORMAT_KEY = "format_version"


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
    torch.save({FORMAT_KEY: FORMAT_VERSION, **state}, partial)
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
    """The state saved in a checkpoint file (or a run dir's ``prefer`` one); an unreadable file (a
    truncated copy, another kind of file) raises :class:`CheckpointError` naming it."""
    file = resolve_checkpoint(path, prefer)
    try:
        state = torch.load(file, map_location=device, weights_only=False)
    except Exception as err:  # noqa: BLE001  (torch.load fails in many ways on a damaged file)
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise CheckpointError(
            f"checkpoint {file} is unreadable ({reason}): truncated or not a checkpoint; nothing was changed"
        ) from None
    if not isinstance(state, dict) or "config" not in state:
        raise CheckpointError(f"checkpoint {file} is not a failsafe-nav checkpoint (no config in it)")
    return state


def check_format(state: dict, file: str | Path) -> None:
    """Refuse to resume from a checkpoint of another layout (see :data:`FORMAT_VERSION`)."""
    version = state.get(FORMAT_KEY, 1)
    if version != FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint {file} has format {version}; this failsafe-nav resumes format {FORMAT_VERSION} only "
            "(written by another version): start a new run, or use the version that wrote it"
        )
