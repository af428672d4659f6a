"""The shipped options' schemas kept on disk, so that start-up (``--help``, tab completion, a composition
error) imports no component class and so no torch.

A schema is generated from its class's signature (:func:`failsafe_nav.arguments.schema_of`), which
means importing the class, and every class imports torch (1.5-3 s on 2 cores before anything is
printed). The schemas are written once as JSON (field names, types, defaults and the
:class:`~failsafe_nav.arguments.Check` factories with their arguments) to
``$XDG_CACHE_HOME/failsafe-nav/schemas-<digest>.json``, the digest taken over every source file of the
package and every shipped option, so that an edited signature or option is never read from a stale
cache (the next start-up rebuilds it from the classes). The classes themselves stay the one source of
truth; the cache is only their transcript. Hydra's ``ConfigSource`` plugins were the alternative,
but they serve YAML, not the typed, checked dataclass nodes the schemas are.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
import typing
from pathlib import Path
from typing import Annotated, Any

from failsafe_nav import arguments

PACKAGE = Path(__file__).resolve().parents[1]
SCALARS = {"int": int, "float": float, "bool": bool, "str": str}
KEPT = 4  # cache files kept per cache dir, the newest


class Uncacheable(TypeError):
    """A schema holds something JSON cannot carry (a check without its factory, an unusual type)."""


def sources_digest(package: Path = PACKAGE) -> str:
    """sha1 over the package's Python sources and shipped YAML options (paths and contents)."""
    digest = hashlib.sha1()
    for path in sorted([*package.rglob("*.py"), *(package / "conf").rglob("*.yaml")]):
        digest.update(str(path.relative_to(package)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def cache_path(digest: str) -> Path:
    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return root / "failsafe-nav" / f"schemas-{digest[:16]}.json"


def type_spec(annotation: Any) -> Any:
    """A field's type as JSON: ``"int"``, ``{"optional": ...}``, ``{"list": ...}``, ``{"dict": ...}``,
    ``{"annotated": type, "checks": [[factory, args], ...]}``, ``{"dataclass": schema}`` or ``"Any"``."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if annotation is Any:
        return "Any"
    for name, scalar in SCALARS.items():
        if annotation is scalar:
            return name
    if origin is Annotated:
        checks = [m for m in annotation.__metadata__ if isinstance(m, arguments.Check)]
        if any(not check.factory for check in checks):
            raise Uncacheable(f"a check without its factory: {[c.allowed for c in checks]}")
        return {"annotated": type_spec(args[0]), "checks": [[c.factory, list(c.factory_args)] for c in checks]}
    if origin is typing.Union and len(args) == 2 and type(None) in args:
        return {"optional": type_spec(next(a for a in args if a is not type(None)))}
    if origin is list and len(args) == 1:
        return {"list": type_spec(args[0])}
    if origin is dict and len(args) == 2 and args[0] is str:
        return {"dict": type_spec(args[1])}
    if dataclasses.is_dataclass(annotation):
        return {"dataclass": schema_spec(annotation)}
    raise Uncacheable(f"type {annotation!r}")


def schema_spec(schema: type) -> dict:
    """A config dataclass as JSON: its name and each field's name, type and default."""
    fields = []
    hints = typing.get_type_hints(schema, include_extras=True)  # a module's string annotations resolved
    for f in dataclasses.fields(schema):
        if f.default_factory is not dataclasses.MISSING:
            value = f.default_factory()
            default = {"factory": value if not dataclasses.is_dataclass(value) else None}
        else:
            default = {"value": f.default}
        fields.append({"name": f.name, "type": type_spec(hints[f.name]), **default})
    json.dumps(fields)  # a default JSON cannot carry raises TypeError here, before anything is written
    return {"name": schema.__name__, "module": schema.__module__, "fields": fields}


def type_from(spec: Any) -> Any:
    """The type :func:`type_spec` wrote."""
    if isinstance(spec, str):
        return Any if spec == "Any" else SCALARS[spec]
    if "annotated" in spec:
        checks = tuple(getattr(arguments, name)(*args) for name, args in spec["checks"])
        return Annotated[(type_from(spec["annotated"]), *checks)]
    if "optional" in spec:
        return typing.Optional[type_from(spec["optional"])]  # noqa: UP045  (OmegaConf wants Optional)
    if "list" in spec:
        return list[type_from(spec["list"])]
    if "dict" in spec:
        return dict[str, type_from(spec["dict"])]
    return schema_from(spec["dataclass"])


def schema_from(spec: dict) -> type:
    """The config dataclass :func:`schema_spec` wrote."""
    fields = []
    for f in spec["fields"]:
        kind = type_from(f["type"])
        if "value" in f:
            default = dataclasses.field(default=f["value"])
        elif f["factory"] is None:  # a nested dataclass built with its own defaults
            default = dataclasses.field(default_factory=kind)
        else:
            value = f["factory"]
            default = dataclasses.field(default_factory=lambda value=value: json.loads(json.dumps(value)))
        fields.append((f["name"], kind, default))
    schema = dataclasses.make_dataclass(spec["name"], fields)
    schema.__module__ = spec["module"]
    return schema


def live_schemas(options) -> list[tuple[str, str, type]]:
    """(group, name, schema) of each ``(group, name, class path)`` of ``options``, from the classes."""
    found = []
    for group, name, target in options:
        component = arguments.resolve_class(target)
        found.append(
            (group, name, component if dataclasses.is_dataclass(component) else arguments.schema_of(component))
        )
    return found


def shipped_schemas(options, cache_dir: Path | None = None) -> list[tuple[str, str, type]]:
    """(group, name, schema) of each shipped option: from the cache when it matches the sources, else
    from the classes, then written to the cache (where the cache dir can be written at all)."""
    digest = sources_digest()
    path = cache_path(digest) if cache_dir is None else cache_dir / f"schemas-{digest[:16]}.json"
    try:
        entries = json.loads(path.read_text())
        return [(group, name, schema_from(spec)) for group, name, spec in entries]
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        pass  # no cache yet, or one this version cannot read: built from the classes
    schemas = live_schemas(options)
    try:
        text = json.dumps([(group, name, schema_spec(schema)) for group, name, schema in schemas])
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("w", dir=path.parent, delete=False, suffix=".tmp") as handle:
            handle.write(text)
        os.replace(handle.name, path)  # atomic: a concurrent start-up reads the old file or the new one
        for old in sorted(path.parent.glob("schemas-*.json"), key=lambda p: p.stat().st_mtime)[:-KEPT]:
            old.unlink(missing_ok=True)  # older sources' caches (other checkouts keep theirs a while)
    except (OSError, Uncacheable, TypeError):
        pass  # a read-only home or an uncacheable schema: start-up stays correct, only slower
    return schemas
