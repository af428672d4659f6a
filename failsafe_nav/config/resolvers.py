"""OmegaConf resolvers the configs use."""

from __future__ import annotations

import hashlib

from omegaconf import OmegaConf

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


def help_groups() -> str:
    from failsafe_nav.cli import help_groups as listing

    return listing()


def register_resolvers() -> None:
    if not OmegaConf.has_resolver("help_groups"):
        OmegaConf.register_new_resolver("help_groups", help_groups)
    if not OmegaConf.has_resolver("sweep_subdir"):
        OmegaConf.register_new_resolver("sweep_subdir", sweep_subdir)
