"""Checked arguments: a component's constructor is the one source of its config.

A component annotates each constructor argument with its type and, where a range applies, a check::

    @checked
    def __init__(self, dt: Annotated[float, positive()] = 0.25,
                 association: Annotated[str, one_of("known", "nearest")] = "known"): ...

:func:`schema_of` turns that signature into the dataclass Hydra types the component's option with
(every argument, its type, its default, ``_target_``), and :func:`check_values` runs the checks: at
start-up on the composed config, and through the :func:`checked` decorator whenever the class is built
from Python. A learning agent, which takes its whole config node, declares a config dataclass beside its
class instead (``DQNAgent.config_class``, BenchMARL's ``IqlConfig`` beside ``Iql``); its fields are
annotated the same way.

This is hydra-zen's ``builds(cls, populate_full_signature=True)`` in a hundred lines. hydra-zen with a
validating wrapper (pydantic, beartype) would add two dependencies outside the project's stack, and its
errors are not the project's one line naming the key: for four groups of keyword-only classes the
generator below reads better. It imports nothing of the project, so every room may use it.
"""

from __future__ import annotations

import collections.abc
import dataclasses
import functools
import inspect
import sys
import types
import typing
from collections.abc import Callable, Mapping
from typing import Annotated, Any, Union


class ConfigError(ValueError):
    """A config value out of range; the message names the full key, the value and what is allowed."""


class CheckpointError(ConfigError):
    """A checkpoint that is missing, unreadable, or does not fit the configured run."""

    label = "checkpoint error"


def short_reason(err: Exception, limit: int = 160) -> str:
    """The first line of ``err``, cut to ``limit`` characters (torch's archive reader says several
    hundred about zip records where the reason is that the file is not a checkpoint)."""
    line = (str(err).strip().splitlines() or [type(err).__name__])[0]
    return line if len(line) <= limit else line[: limit - 3] + "..."


@dataclasses.dataclass(frozen=True)
class Check:
    """A range check carried as ``Annotated`` metadata: ``test(value)`` and what ``allowed`` means;
    ``factory`` and ``factory_args``, the function of this module that made it and its arguments
    (how the start-up schema cache, config/schema_cache.py, writes it down and builds it again)."""

    test: Callable[[Any], bool]
    allowed: str
    factory: str = ""
    factory_args: tuple = ()

    def passes(self, value: Any) -> bool:
        try:
            return bool(self.test(value))
        except (TypeError, ValueError):
            return False


def positive() -> Check:
    return Check(lambda v: v > 0, "a number > 0", "positive")


def non_negative() -> Check:
    return Check(lambda v: v >= 0, "a number >= 0", "non_negative")


def at_least(low: int) -> Check:
    return Check(lambda v: v >= low, f"an integer >= {low}", "at_least", (low,))


def probability() -> Check:
    return Check(lambda v: 0.0 <= v <= 1.0, "a number in [0, 1]", "probability")


def unit_interval_open() -> Check:
    return Check(lambda v: 0.0 <= v < 1.0, "a number in [0, 1)", "unit_interval_open")


def each_in_unit_interval_open() -> Check:
    return Check(
        lambda v: all(0.0 <= float(c) < 1.0 for c in v), "a list of numbers in [0, 1)", "each_in_unit_interval_open"
    )


def each_probability_positive() -> Check:
    return Check(
        lambda v: len(v) > 0 and all(0.0 < float(c) <= 1.0 for c in v),
        "a non-empty list of numbers in (0, 1]",
        "each_probability_positive",
    )


def each_positive() -> Check:
    return Check(lambda v: all(c > 0 for c in v), "a list of integers > 0", "each_positive")


def non_empty() -> Check:
    return Check(lambda v: len(v) > 0, "a non-empty list", "non_empty")


def file_name() -> Check:
    return Check(
        lambda v: v is None or (bool(v) and "/" not in v and v not in (".", "..")),
        "a plain file name (no '/'), or null",
        "file_name",
    )


def one_of(*options: str) -> Check:
    return Check(lambda v: v in options, "one of " + ", ".join(options), "one_of", options)


def checks_of(annotation: Any) -> list[Check]:
    """The :class:`Check` objects in an ``Annotated`` annotation (none for a plain type)."""
    return [m for m in getattr(annotation, "__metadata__", ()) if isinstance(m, Check)]


def _hints(function_or_class) -> dict[str, Any]:
    try:
        return typing.get_type_hints(function_or_class, include_extras=True)
    except (NameError, TypeError):  # an annotation that names something only a type checker sees
        return {}


SCALARS = (int, float, bool, str)


def config_type(annotation: Any) -> Any:
    """``annotation`` as OmegaConf can type a field with (scalars, lists, str-keyed dicts, Optional,
    ``Annotated`` kept for its checks); anything else (a tensor, a Localiser, a callable) is ``Any``."""
    if annotation is inspect.Parameter.empty or annotation is Any:
        return Any
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is Annotated:
        inner = config_type(args[0])
        return Any if inner is Any else Annotated[(inner, *annotation.__metadata__)]
    if annotation in SCALARS:
        return annotation
    if origin in (Union, types.UnionType):
        kept = [a for a in args if a is not type(None)]
        if len(kept) == 1 and len(kept) < len(args):
            inner = config_type(kept[0])
            return Any if inner is Any else typing.Optional[inner]  # noqa: UP045  (OmegaConf wants Optional)
        return Any
    if origin in (list, tuple, collections.abc.Sequence) and args:
        item = args[0]
        if item in SCALARS and (origin is not tuple or len(args) == 1 or args[1] is Ellipsis):
            return list[item]
        return Any
    if origin in (dict, collections.abc.Mapping) and args and args[0] is str:
        value = config_type(args[1])
        return dict[str, value] if value is not Any else dict[str, Any]
    return Any


def _default_field(default: Any) -> dataclasses.Field:
    if default is inspect.Parameter.empty:
        return dataclasses.field(default="???")  # OmegaConf's MISSING: the option must set it
    if isinstance(default, tuple):
        default = list(default)
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=functools.partial(type(default), default))
    return dataclasses.field(default=default)


def arguments_of(cls: type) -> dict[str, inspect.Parameter] | None:
    """The keyword arguments ``cls(...)`` accepts, each with its annotation resolved, following
    ``**kwargs`` up the MRO (a subclass's own arguments first); None when an ``__init__`` takes
    ``**kwargs`` no base names (anything goes)."""
    found: dict[str, inspect.Parameter] = {}
    for base in cls.__mro__:
        init = base.__dict__.get("__init__")
        if init is None:
            continue
        if base is object:
            return found if not found else None
        init = inspect.unwrap(init)
        if not inspect.isfunction(init):  # a builtin's __init__: its arguments are not known
            return None
        hints = _hints(init)
        parameters = list(inspect.signature(init).parameters.values())[1:]  # without self
        for p in parameters:
            if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name not in found:
                found[p.name] = p.replace(annotation=hints.get(p.name, p.annotation))
        if not any(p.kind is p.VAR_KEYWORD for p in parameters):
            return found
    return None


def target_of(cls: type) -> str:
    """The ``_target_`` path of ``cls`` (as the package exports it when it does)."""
    package = cls.__module__.rsplit(".", 1)[0]
    module = sys.modules.get(package)
    if module is not None and getattr(module, cls.__name__, None) is cls:
        return f"{package}.{cls.__name__}"
    return f"{cls.__module__}.{cls.__qualname__}"


@functools.cache
def schema_of(cls: type) -> type | None:
    """The config dataclass of ``cls``: its ``config_class`` when it takes its whole config node (a
    learning agent; None: untyped), else one field per constructor argument (type, default, checks)
    plus ``_target_``."""
    if hasattr(cls, "config_class"):
        return cls.config_class
    arguments = arguments_of(cls)
    if arguments is None:
        raise TypeError(f"{cls.__qualname__} takes **kwargs that no base names: its config cannot be derived")
    fields = [("_target_", str, dataclasses.field(default=target_of(cls)))]
    fields += [(name, config_type(p.annotation), _default_field(p.default)) for name, p in arguments.items()]
    schema = dataclasses.make_dataclass(f"{cls.__name__}Config", fields)
    schema.__module__ = cls.__module__
    return schema


def check_values(schema_or_callable, values: Mapping[str, Any], prefix: str = "") -> None:
    """Raise :class:`ConfigError` for the first value of ``values`` that fails its annotated check
    (the fields of a dataclass, or the parameters of a function), or a ``min_x`` above its ``max_x``."""
    hints = _hints(schema_or_callable)
    for name, value in values.items():
        for check in checks_of(hints.get(name)):
            if isinstance(value, str) and value.startswith("${"):
                continue  # an unresolved interpolation: checked once resolved
            if not check.passes(value):
                raise ConfigError(f"{prefix}{name}={value!r} is not allowed: expected {check.allowed}")
    for name, low in values.items():  # a min_x / max_x pair
        high = values.get("max_" + name[4:]) if name.startswith("min_") else None
        if isinstance(low, int | float) and isinstance(high, int | float) and low > high:
            raise ConfigError(
                f"{prefix}{name}={low!r} is greater than {prefix}max_{name[4:]}={high!r}: expected min <= max"
            )


def checked(init):
    """Run the annotated checks of ``init``'s arguments before it (one line naming the argument)."""
    signature = inspect.signature(init)

    @functools.wraps(init)
    def wrapper(self, *args, **kwargs):
        bound = signature.bind(self, *args, **kwargs)
        values = {k: v for k, v in bound.arguments.items() if k != "self"}
        check_values(init, {k: list(v) if isinstance(v, tuple) else v for k, v in values.items()})
        return init(self, *args, **kwargs)

    return wrapper


@functools.cache
def resolve_class(path: str) -> type:
    """The class (or callable) a ``_target_`` names, resolved once per process (Hydra's lookup;
    a failure is not cached). Validation, registration and the env chain all go through it."""
    from hydra.utils import get_class

    return get_class(path)


def import_class(path: str, key: str) -> type:
    """The class (or callable) at ``path``, resolved once per process; one line naming
    ``key._target_`` when it cannot be imported (a failure is not cached)."""
    try:
        return resolve_class(path)
    except Exception as err:  # noqa: BLE001  (Hydra wraps import errors in several types)
        cause = err.__cause__ or err
        raise ConfigError(f"{key}._target_={path!r} cannot be imported: {cause}") from None


def build_from(node):
    """The object a config node describes, built as Hydra's ``instantiate`` would, with each ``_target_``
    resolved through :func:`resolve_class` (once per process, however many envs a run builds): its
    arguments first, so nested nodes with a ``_target_`` (a mixed map's components) are built too;
    keys starting with ``_`` are Hydra's and are not passed."""
    if isinstance(node, Mapping):
        built = {k: build_from(v) for k, v in node.items() if not (isinstance(k, str) and k.startswith("_"))}
        target = node.get("_target_")
        return resolve_class(target)(**built) if target else built
    if isinstance(node, collections.abc.Sequence) and not isinstance(node, str | bytes):
        return [build_from(v) for v in node]
    return node
