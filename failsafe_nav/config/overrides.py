"""Hydra override strings read with Hydra's own parser (``key=value``, ``+key=...``, ``~key``,
``group@package=option``, sweeps), so every command splits them the same way Hydra does."""

from __future__ import annotations

from collections.abc import Iterable

from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import Override

from failsafe_nav.config.checks import ConfigError

_PARSER = OverridesParser.create()


def parse_override(override: str) -> Override:
    """One override parsed by Hydra; a malformed one raises :class:`ConfigError` naming it."""
    try:
        (parsed,) = _PARSER.parse_overrides([override])
    except Exception as err:  # noqa: BLE001  (Hydra raises OverrideParseException and others)
        raise ConfigError(f"override {override!r} is not Hydra override syntax: {str(err).splitlines()[0]}") from None
    return parsed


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
