"""OmegaConf resolvers the configs use."""

from __future__ import annotations

from omegaconf import OmegaConf

from failsafe_nav.run_dirs import sweep_subdir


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
