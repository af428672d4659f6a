"""Start-up checks: every field's range, plus the few rules that span fields."""

from __future__ import annotations

import dataclasses
import math

from omegaconf import DictConfig, ListConfig, OmegaConf, open_dict
from omegaconf.errors import OmegaConfBaseException

from failsafe_nav.arguments import ConfigError, check_values, import_class, schema_of
from failsafe_nav.capabilities import capabilities_of, is_planner
from failsafe_nav.config.compose import compose_option, group_options
from failsafe_nav.config.schema import COMPONENT_GROUPS

# the reward every reward option must extend (its fields drive the endpoint rules and the evaluation)
REWARD_BASE_PATH = "failsafe_nav.transforms.FailsafeReward"
HYDRA_KEYS = ("_target_", "_recursive_", "_convert_", "_partial_", "_args_")


def not_privileged(key: str, value: str) -> ConfigError:
    """A teacher whose policy is not an oracle planner (training/teacher.py says it too)."""
    return ConfigError(
        f"{key}={value} is not a privileged policy (an oracle planner such as agent/coastal_planner, whose "
        "capabilities say privileged=True): there is nothing to learn from it"
    )


def component_nodes(cfg: DictConfig):
    """(group, key, parent, name) of every node built from a class: the component groups, the
    teacher's policy, the localisers of ``eval.under``, the maps of ``eval.maps``."""
    for group in COMPONENT_GROUPS:
        if isinstance(cfg.get(group), DictConfig):
            yield group, group, cfg, group
    teacher = cfg.get("teacher")
    if isinstance(teacher, DictConfig) and isinstance(teacher.get("policy"), DictConfig):
        yield "agent", "teacher.policy", teacher, "policy"
    for field_name, group in (("under", "localiser"), ("maps", "map")):
        options = cfg.eval.get(field_name) if isinstance(cfg.get("eval"), DictConfig) else None
        for name in options if isinstance(options, DictConfig) else ():
            if isinstance(options[name], DictConfig):
                yield group, f"eval.{field_name}.{name}", options, name


def unknown_keys(node: DictConfig, schema) -> list[str]:
    """The keys of ``node`` that are not fields of the dataclass ``schema`` (nor Hydra's own)."""
    names = [f.name for f in dataclasses.fields(schema)]
    return [k for k in node if k not in names and k not in HYDRA_KEYS]


def apply_class_schemas(cfg: DictConfig) -> None:
    """Type every component node by its class's schema (:func:`failsafe_nav.arguments.schema_of`), in
    place: a missing class, a misspelt or unknown key, or a value of the wrong type fails here in one
    line, also in a user's option that inherits a project option and adds its own class's arguments
    (the component groups' schema nodes accept new keys, see ``schema.COMPONENT_GROUPS``)."""
    for group, key, parent, name in component_nodes(cfg):
        node = parent[name]
        if "_target_" not in node:
            raise ConfigError(
                f"{key}._target_ is missing ({key}={node.get('name', '?')}): name the option's class, or list "
                f"/schema/{group}/<a shipped option>@_here_ first in the option's defaults"
            )
        cls = import_class(node._target_, key)
        if group == "reward" and not (isinstance(cls, type) and issubclass(cls, import_class(REWARD_BASE_PATH, key))):
            raise ConfigError(
                f"{key}._target_={node._target_!r} is not a subclass of failsafe_nav.transforms.FailsafeReward: "
                "the endpoint rules and the evaluation read its fields (goal_tolerance, min_landmarks)"
            )
        if key == "teacher.policy" and not capabilities_of(cls).privileged:  # a learner teaches nothing
            raise not_privileged(f"{key}._target_", repr(node._target_))
        try:
            schema = schema_of(cls) if isinstance(cls, type) else None
        except TypeError:  # **kwargs that no base names: anything goes
            continue
        if schema is None:
            continue
        unknown = unknown_keys(node, schema)
        if unknown and group == "map" and unknown[0] == "path":
            raise ConfigError(
                f"{key}.path needs map=file ({node._target_} generates maps, it reads no file): add map=file"
            )
        if unknown:
            takes = ", ".join(sorted(f.name for f in dataclasses.fields(schema) if f.name != "_target_"))
            raise ConfigError(
                f"{key}.{unknown[0]} is not an argument of {node._target_} (it takes {takes or 'no arguments'}): "
                "check the spelling, or add the argument to the class (to its config_class, for a learning agent)"
            )
        typed = OmegaConf.structured(schema)
        try:
            # from a plain container: a subclass's schema is not a subclass of its parent's schema
            typed.merge_with(OmegaConf.to_container(node, resolve=False))
        except OmegaConfBaseException as err:  # OmegaConf's error, as the project's one line
            where = f"{key}.{err.key}" if getattr(err, "key", None) else key
            raise ConfigError(f"{where}: {getattr(err, 'msg', str(err)).splitlines()[0]}") from None
        with open_dict(parent):
            parent[name] = typed


def _check_node(node: DictConfig, path: str, open_groups: tuple[str, ...] = ()) -> None:
    """Every typed node holds only its schema's keys and passes its checks (``check_values``); finite
    numbers. Nodes under ``open_groups`` may hold keys beyond their schema (before
    :func:`apply_class_schemas` has typed them by their class)."""
    schema = OmegaConf.get_type(node)
    if dataclasses.is_dataclass(schema):
        # a root section is closed: Hydra's ``+train.foo=1`` adds a key even to a typed node (the root
        # itself stays open to ``+tag=...``)
        unknown = unknown_keys(node, schema)
        if unknown and path and path.split(".")[0] not in open_groups:
            names = ", ".join(f.name for f in dataclasses.fields(schema))
            raise ConfigError(f"{path}.{unknown[0]} is not a key of {path} (it has {names})")
        values = {}
        for f in dataclasses.fields(schema):
            if f.name in node and not OmegaConf.is_missing(node, f.name):
                value = node[f.name]
                values[f.name] = list(value) if isinstance(value, ListConfig) else value
        check_values(schema, values, prefix=f"{path}." if path else "")
    for name, child in node.items_ex(resolve=False):
        key = f"{path}.{name}" if path else str(name)
        if OmegaConf.is_interpolation(node, name):
            continue  # checked where it points
        if isinstance(child, DictConfig):
            _check_node(child, key, open_groups)
            continue
        values = list(child) if isinstance(child, ListConfig) else [child]
        if any(isinstance(v, float) and not math.isfinite(v) for v in values):
            raise ConfigError(f"{key}={child!r} is not allowed: expected finite numbers")


def check_options(cfg: DictConfig) -> None:
    """Each option's own rules that span groups: a map's, localiser's, reward's or teacher's classmethod
    ``check_option(node, cfg, key)`` (a scene generator's route fits the episode, a map file is named,
    a localiser's own map holds the map's landmarks) and the learning agent's ``check_config(cfg)``."""
    for group, key, parent, name in component_nodes(cfg):
        cls = import_class(parent[name]._target_, key)
        if key == "agent" and hasattr(cls, "check_config"):
            cls.check_config(cfg)
        elif group != "agent" and hasattr(cls, "check_option"):
            cls.check_option(parent[name], cfg, key)


def check_references(cfg: DictConfig) -> None:
    """Each name of ``eval.references`` is an agent option whose class is a planner (needs no
    training); ConfigError in one line otherwise."""
    for name in cfg.eval.references:
        node = compose_option("agent", name, "eval.references")
        if not is_planner(import_class(node._target_, f"eval.references {name}")):
            planners = [o for o in group_options("agent") if is_planner(option_class(o))]
            raise ConfigError(
                f"eval.references: agent={name} is a learning agent, not a reference: name planners that need "
                f"no training ({', '.join(planners)})"
            )


def option_class(name: str) -> type:
    """The class of the shipped agent option ``name``."""
    return import_class(compose_option("agent", name, "agent")._target_, "agent")


def check_nested_values(cls: type, node: dict, path: str) -> None:
    """The annotated checks of ``cls``'s arguments on a nested component's values (a mixed map's
    component, a planner's predictor), which no option schema types: ConfigError naming the key."""
    try:
        schema = schema_of(cls)
    except TypeError:  # **kwargs that no base names: nothing to check against
        return
    if schema is not None:
        values = {k: v for k, v in node.items() if k != "_target_" and not isinstance(v, dict | list)}
        check_values(schema, values, prefix=f"{path}.")


def check_targets(node, path: str = "") -> None:
    """Every ``_target_`` in ``node`` (the config as a plain container, or a DictConfig), nested
    components included (a mixed map's), importable; ConfigError naming its key otherwise (the group
    options' own are checked with their schemas too)."""
    if isinstance(node, DictConfig):
        node = OmegaConf.to_container(node, resolve=False)
    if isinstance(node, dict):
        for key, value in node.items():
            here = f"{path}.{key}" if path else str(key)
            if key != "_target_":
                check_targets(value, here)
            elif not isinstance(value, str):
                raise ConfigError(f"{here}={value!r} is not a class path (a string such as 'package.module.Class')")
            elif not value.startswith("${"):  # an interpolation resolves to a checked one
                cls = import_class(value, path)
                if path.count(".") and isinstance(cls, type):  # a nested component: its own arguments' checks
                    check_nested_values(cls, node, path)
    elif isinstance(node, list):
        for index, item in enumerate(node):
            check_targets(item, f"{path}[{index}]")


def validate(cfg: DictConfig) -> DictConfig:
    """Raise :class:`ConfigError` naming the first bad key; return ``cfg`` when all is well (options
    of a user's own classes typed in place by :func:`apply_class_schemas`)."""
    # first what needs no component class: a value out of range in a root section or a shipped
    # option is refused before any class (and so torch) is imported (docs/performance.md, start-up)
    _check_node(cfg, "", open_groups=COMPONENT_GROUPS)
    if cfg.train.frames_per_batch % cfg.env.num_envs:
        raise ConfigError(
            f"train.frames_per_batch={cfg.train.frames_per_batch} is not a multiple of "
            f"env.num_envs={cfg.env.num_envs}: every batch must hold whole env steps"
        )
    if cfg.eval.stop_confidences and cfg.eval.stop_validation_seed == cfg.eval.seed:
        raise ConfigError(
            f"eval.stop_validation_seed={cfg.eval.stop_validation_seed} equals eval.seed: the stop rule's "
            "confidence must be chosen on other episodes than those it is reported on"
        )
    check_targets(cfg)
    apply_class_schemas(cfg)
    _check_node(cfg, "")
    check_options(cfg)
    if cfg.eval.references:
        check_references(cfg)
    return cfg
