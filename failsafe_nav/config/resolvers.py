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
    """Every config group with its options, one per line (for ``--help``): the groups on Hydra's
    search path, the user's included, without Hydra's own groups and the schema entries."""
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.object_type import ObjectType

    loader = GlobalHydra.instance().config_loader()

    def groups(parent: str = ""):
        for name in sorted(loader.list_groups(parent)):
            group = f"{parent}/{name}" if parent else name
            if group in ("hydra", "schema"):
                continue
            if loader.get_group_options(group, ObjectType.CONFIG):
                yield group
            yield from groups(group)

    listed = list(groups())
    width = max((len(g) for g in listed), default=0)
    return "\n".join(f"  {g.ljust(width)}  {', '.join(sorted(loader.get_group_options(g)))}" for g in listed)


def register_resolvers() -> None:
    if not OmegaConf.has_resolver("help_groups"):
        OmegaConf.register_new_resolver("help_groups", help_groups)
    if not OmegaConf.has_resolver("sweep_subdir"):
        OmegaConf.register_new_resolver("sweep_subdir", sweep_subdir)
