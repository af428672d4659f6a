"""Start-up checks: every field's range, plus the few rules that span fields."""

from __future__ import annotations

import dataclasses
import math

from omegaconf import DictConfig, ListConfig, OmegaConf, open_dict
from omegaconf.errors import OmegaConfBaseException

from failsafe_nav.config.checks import ConfigError

# groups whose option may be a class of the user's own, with arguments no schema here knows
EXTENSIBLE_GROUPS = ("map", "localiser", "reward", "agent")


def import_class(path: str, key: str) -> type:
    """The class (or callable) at ``path``; one line naming ``key._target_`` when it cannot be imported."""
    from hydra.utils import get_class

    try:
        return get_class(path)
    except Exception as err:  # noqa: BLE001  (Hydra wraps import errors in several types)
        cause = err.__cause__ or err
        raise ConfigError(f"{key}._target_={path!r} cannot be imported: {cause}") from None


def schema_for_class(cls: type, group: str) -> type | None:
    """The schema of the nearest class in ``cls``'s MRO that a ``group`` option of this project targets."""
    from failsafe_nav.config.schema import SCHEMAS

    by_class = {}
    for schema in SCHEMAS.get(group, {}).values():
        target = getattr(schema, "_target_", None)
        if isinstance(target, str):
            by_class.setdefault(import_class(target, group), schema)
    return next((by_class[base] for base in cls.__mro__ if base in by_class), None)


def _typed_by_class(node: DictConfig, group: str, key: str) -> DictConfig:
    """An untyped option (a user's YAML without a schema) typed by its class's nearest project base:
    the project's fields get their defaults, types and range checks, the class's own extra
    arguments stay as they are."""
    cls = import_class(node._target_, key)
    schema = schema_for_class(cls, group)
    if schema is None:
        if group == "reward":
            from failsafe_nav.config.schema import RewardConfig

            raise ConfigError(
                f"{key}._target_={node._target_!r} is not a subclass of {RewardConfig._target_}: "
                "the endpoint rules and the evaluation read its fields (goal_tolerance, min_landmarks)"
            )
        return node
    base = OmegaConf.structured(schema)
    OmegaConf.set_struct(base, False)
    try:
        typed = OmegaConf.merge(base, node)
    except OmegaConfBaseException as err:
        where = f"{key}.{err.key}" if getattr(err, "key", None) else key
        raise ConfigError(f"{where}: {getattr(err, 'msg', err)}".splitlines()[0]) from None
    OmegaConf.set_struct(typed, True)
    return typed


def _extensible_nodes(cfg: DictConfig):
    for group in EXTENSIBLE_GROUPS:
        if isinstance(cfg.get(group), DictConfig):
            yield group, group, cfg, group
    evaluation = cfg.get("eval")
    if isinstance(evaluation, DictConfig):
        for field_name, group in (("under", "localiser"), ("maps", "map")):
            options = evaluation.get(field_name)
            if isinstance(options, DictConfig):
                for name in options:
                    if isinstance(options[name], DictConfig):
                        yield group, f"eval.{field_name}.{name}", options, name


HYDRA_KEYS = ("_target_", "_recursive_", "_convert_", "_partial_", "_args_")


def constructor_arguments(cls: type) -> set[str] | None:
    """The keyword arguments ``cls(...)`` accepts, following ``**kwargs`` up the MRO; None when an
    ``__init__`` takes ``**kwargs`` that no base's ``__init__`` names (anything goes)."""
    import inspect

    names: set[str] = set()
    for base in cls.__mro__:
        init = base.__dict__.get("__init__")
        if init is None:
            continue
        if base is object:
            return names if not names else None  # **kwargs that reach object: swallowed by the class
        parameters = inspect.signature(init).parameters.values()
        names.update(p.name for p in parameters if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY))
        names.discard("self")
        if not any(p.kind is p.VAR_KEYWORD for p in parameters):
            return names
    return None


def check_unknown_keys(cfg: DictConfig) -> None:
    """Every key of a map, localiser or reward option is an argument of its class: a misspelt key
    fails here in one line, also in options that inherit a project option (``defaults: [failsafe]``)
    and add their class's own arguments, whose schema nodes therefore accept new keys."""
    # the open groups are built by instantiate, so their keys are the class's arguments; an agent
    # is built from its whole node instead, so its keys are its schema's
    from failsafe_nav.config.schema import OPEN_GROUPS

    for group, key, parent, name in _extensible_nodes(cfg):
        node = parent[name]
        if group not in OPEN_GROUPS or "_target_" not in node:
            continue
        cls = import_class(node._target_, key)
        accepted = constructor_arguments(cls) if isinstance(cls, type) else None
        if accepted is None:
            continue
        unknown = [k for k in node if k not in accepted and k not in HYDRA_KEYS]
        if unknown:
            raise ConfigError(
                f"{key}.{unknown[0]} is not an argument of {node._target_} (it takes {', '.join(sorted(accepted))}): "
                "check the spelling, or add the argument to the class"
            )
        OmegaConf.set_struct(node, True)


def apply_class_schemas(cfg: DictConfig) -> None:
    """Type every map, localiser and reward option that came without a schema (see
    :func:`_typed_by_class`), in place."""
    for group, key, parent, name in _extensible_nodes(cfg):
        node = parent[name]
        if OmegaConf.get_type(node) is not dict or "_target_" not in node:
            continue
        typed = _typed_by_class(node, group, key)
        if typed is not node:
            with open_dict(parent):
                parent[name] = typed


def _check_node(node: DictConfig, path: str) -> None:
    schema = OmegaConf.get_type(node)
    if dataclasses.is_dataclass(schema):
        for f in dataclasses.fields(schema):
            test = f.metadata.get("check")
            if test is None or f.name not in node:
                continue
            value = node[f.name]
            key = f"{path}.{f.name}" if path else f.name
            if isinstance(value, ListConfig):
                value = list(value)
            try:
                ok = test(value)
            except TypeError:
                ok = False
            if not ok:
                raise ConfigError(f"{key}={value!r} is not allowed: expected {f.metadata['allowed']}")
    for name in node:
        if isinstance(name, str) and name.startswith("min_"):
            other = "max_" + name[4:]
            if other in node and node[name] > node[other]:
                where = f"{path}." if path else ""
                raise ConfigError(
                    f"{where}{name}={node[name]!r} is greater than {where}{other}={node[other]!r}: expected min <= max"
                )
    for name, child in node.items_ex(resolve=False):
        key = f"{path}.{name}" if path else str(name)
        if isinstance(child, DictConfig):
            _check_node(child, key)
        elif isinstance(child, ListConfig):
            values = list(child)
            if any(isinstance(v, float) and not math.isfinite(v) for v in values):
                raise ConfigError(f"{key}={values!r} is not allowed: expected finite numbers")
        elif isinstance(child, float) and not math.isfinite(child):
            raise ConfigError(f"{key}={child!r} is not allowed: expected a finite number")


def _map_nodes(cfg: DictConfig):
    """(key, node) of every map generator the config builds: the map, a mix's components, eval.maps."""
    nodes = [("map", cfg.get("map"))]
    nodes += [(f"eval.maps.{name}", node) for name, node in (cfg.get("eval", {}).get("maps") or {}).items()]
    for key, node in nodes:
        if not isinstance(node, DictConfig):
            continue
        yield key, node
        for name, component in (node.get("components") or {}).items():
            if isinstance(component, DictConfig):
                yield f"{key}.components.{name}", component


def check_routes(cfg: DictConfig) -> None:
    """Generators that place start and goal themselves (those with ``longest_route``) must build and
    their longest intended route must fit the episode: ``env.max_steps * env.dt * max(v)`` m."""
    from hydra.utils import instantiate

    budget = cfg.env.max_steps * cfg.env.dt * max(cfg.env.linear_velocities)
    for key, node in _map_nodes(cfg):
        if "_target_" not in node or not hasattr(import_class(node._target_, key), "longest_route"):
            continue
        try:
            generator = instantiate(node)
        except Exception as err:  # noqa: BLE001  (Hydra wraps the generator's ValueError)
            raise ConfigError(f"{key}.{err.__cause__ or err}".splitlines()[0]) from None
        route = generator.longest_route()
        if route > budget:
            raise ConfigError(
                f"{key}: its longest intended route is {route:.1f} m, more than env.max_steps={cfg.env.max_steps} "
                f"x env.dt={cfg.env.dt} s x {max(cfg.env.linear_velocities)} m/s = {budget:.1f} m: "
                f"raise env.max_steps or shorten the scenes ({key}.max_open and the offsets or depths)"
            )


def check_map_capacity(cfg: DictConfig) -> None:
    """A localiser's own map (``localiser.max_landmarks`` > 0) must hold every landmark the
    training map can show: fewer slots leave true landmarks unmapped however good the filter."""
    capacity = cfg.get("localiser", {}).get("max_landmarks", 0) if isinstance(cfg.get("localiser"), DictConfig) else 0
    if not capacity:
        return
    shown = [node.get("max_landmarks") for key, node in _map_nodes(cfg) if key.startswith("map")]
    shown = [n for n in shown if isinstance(n, int)]
    if shown and capacity < max(shown):
        raise ConfigError(
            f"localiser.max_landmarks={capacity} is below the {max(shown)} landmarks the map can show "
            f"(map.max_landmarks): raise it, or 0 for one map slot per landmark slot"
        )


def check_agent(cfg: DictConfig) -> None:
    """The agent option names an importable class; a learning agent's own cross-group rules hold."""
    agent = cfg.get("agent")
    if not isinstance(agent, DictConfig) or "_target_" not in agent:
        name = agent.get("name", "?") if isinstance(agent, DictConfig) else agent
        raise ConfigError(
            f"agent._target_ is missing (agent={name}): name the agent's class (a subclass of "
            "failsafe_nav.agents.Agent), or list /schema/agent/dqn@_here_ first in the option's defaults"
        )
    check = getattr(import_class(agent._target_, "agent"), "check_config", None)
    if check is not None:  # a learning agent's own rules (Agent.check_config)
        check(cfg)


def validate(cfg: DictConfig) -> DictConfig:
    """Raise :class:`ConfigError` naming the first bad key; return ``cfg`` when all is well (options
    of a user's own classes typed in place by :func:`apply_class_schemas`)."""
    apply_class_schemas(cfg)
    check_unknown_keys(cfg)
    _check_node(cfg, "")
    if cfg.train.frames_per_batch % cfg.env.num_envs:
        raise ConfigError(
            f"train.frames_per_batch={cfg.train.frames_per_batch} is not a multiple of "
            f"env.num_envs={cfg.env.num_envs}: every batch must hold whole env steps"
        )
    check_agent(cfg)
    if cfg.eval.stop_confidences and cfg.eval.stop_validation_seed == cfg.eval.seed:
        raise ConfigError(
            f"eval.stop_validation_seed={cfg.eval.stop_validation_seed} equals eval.seed: the stop rule's "
            "confidence must be chosen on other episodes than those it is reported on"
        )
    if cfg.map.get("_target_", "").endswith("FileMap") and not cfg.map.path:
        raise ConfigError("map.path is empty: map=file needs map.path=/path/to/map.yaml")
    check_routes(cfg)
    check_map_capacity(cfg)
    return cfg
