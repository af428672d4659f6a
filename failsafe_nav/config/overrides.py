"""Hydra override strings read with Hydra's own parser (``key=value``, ``+key=...``, ``~key``,
``group@package=option``, sweeps), so every command splits them the same way Hydra does."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable

from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import Override

from failsafe_nav.arguments import ConfigError
from failsafe_nav.config.compose import group_options
from failsafe_nav.config.schema import Config

_PARSER = OverridesParser.create()


def parse_override(override: str) -> Override:
    """One override parsed by Hydra; a malformed one raises :class:`ConfigError` naming it."""
    try:
        (parsed,) = _PARSER.parse_overrides([override])
    except Exception as err:  # noqa: BLE001  (Hydra raises OverrideParseException and others)
        raise ConfigError(
            f"override {override!r} is not Hydra override syntax: {str(err).splitlines()[0]}{quoting_hint(override)}"
        ) from None
    return parsed


def quoting_hint(override: str) -> str:
    """How to pass a value holding Hydra's own characters (a sweep job's dir: ``seed=0,arm=x``), when it does."""
    key, _, value = override.partition("=")
    if not any(mark in value for mark in "=,") or value[:1] in "'\"":
        return ""
    return f" (a value holding = or , is quoted: {key}=\"'{value}'\" in the shell)"


def override_key(override: str) -> str:
    """The key or group an override sets (``+experiment=x`` -> ``experiment``)."""
    return parse_override(override).key_or_group


def override_root(override: str) -> str:
    """The top-level section of that key (``train.total_frames=1`` -> ``train``)."""
    return override_key(override).split(".")[0]


def override_value(override: str) -> str:
    """The value as written (``seed=3`` -> ``3``; a sweep as Hydra prints it)."""
    parsed = parse_override(override)
    return str(parsed.value()) if parsed.is_sweep_override() else parsed.get_value_element_as_str()


def without_keys(overrides: Iterable[str], keys: Iterable[str]) -> list[str]:
    """``overrides`` except those that set one of ``keys``."""
    keys = set(keys)
    return [o for o in overrides if override_key(o) not in keys]


# old key -> new key: an old name on the command line fails with the new one named
RENAMED_KEYS = {
    "train.eval_every_frames": "train.validation_every_frames",
    "train.eval_episodes": "train.validation_episodes",
    "train.eval_seed": "train.validation_seed",
    # DQN's own keys moved to its schema when agents became selectable (agent=dqn,ppo)
    "train.init_random_frames": "agent.init_random_frames",
    "train.updates_per_batch": "agent.updates_per_batch",
    "train.checkpoint_replay_buffer": "agent.checkpoint_replay_buffer",
    "train.keep_replay_buffer": "agent.keep_replay_buffer",
}


def check_renamed_keys(overrides: Iterable[str]) -> None:
    """Raise :class:`ConfigError` naming the new key for an override that uses a renamed one."""
    for override in overrides:
        key = override_key(override)
        if key in RENAMED_KEYS:
            raise ConfigError(f"{key} was renamed {RENAMED_KEYS[key]}: use {RENAMED_KEYS[key]}=...")


def check_deletions(overrides: Iterable[str]) -> None:
    """Raise :class:`ConfigError` for ``~key`` deleting a root key every run needs (``~seed``: a
    crash later; ``~recorder``: the group's option goes but the schema's section stays, so the
    recorder would silently keep recording)."""
    required = {f.name for f in dataclasses.fields(Config)}
    for override in overrides:
        parsed = parse_override(override)
        if not parsed.is_delete() or parsed.key_or_group not in required:
            continue
        key = parsed.key_or_group
        hint = f"{key}=none turns it off" if "none" in group_options(key) else f"set {key}=... instead"
        raise ConfigError(f"~{key} deletes a key every run needs: {hint}")


def check_group_values(overrides: Iterable[str]) -> None:
    """Raise :class:`ConfigError` for a config group set to anything but an option's name (``teacher=null``,
    ``env=-1``, ``map={}``), which Hydra refuses with a traceback."""
    for override in overrides:
        parsed = parse_override(override)
        if parsed.is_delete() or parsed.is_sweep_override():
            continue
        value = parsed.value()
        if isinstance(value, str) or (isinstance(value, list) and all(isinstance(v, str) for v in value)):
            continue
        options = group_options(parsed.key_or_group)  # none: not a group, the value is the key's own
        if options:
            raise ConfigError(
                f"{parsed.key_or_group}={parsed.get_value_element_as_str()}: the {parsed.key_or_group} group "
                f"takes an option's name (options: {', '.join(options)})"
            )


def check_command_overrides(overrides: Iterable[str]) -> None:
    """The checks made on a command's overrides before composing: renamed keys, deleted root keys,
    groups set to null."""
    overrides = list(overrides)
    check_renamed_keys(overrides)
    check_deletions(overrides)
    check_group_values(overrides)
