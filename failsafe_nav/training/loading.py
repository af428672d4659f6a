"""The run behind a checkpoint, for evaluating it: the config its training run was started with (its
``.hydra/overrides.yaml`` and search path, or the config the checkpoint stores), what differs from
it, and its greedy policy rebuilt by the agent class that trained it (beside :func:`load_policy`,
which loads the weights alone)."""

from __future__ import annotations

import logging
from pathlib import Path

import yaml
from hydra import compose
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf, open_dict

from failsafe_nav.agents.base import agent_target
from failsafe_nav.arguments import CheckpointError, build_from, short_reason
from failsafe_nav.capabilities import capabilities_of
from failsafe_nav.config import ConfigError, validate
from failsafe_nav.config.overrides import override_key, override_root, override_value, parse_override
from failsafe_nav.pipeline import run_parts
from failsafe_nav.training.checkpoint import (
    BEST,
    check_agent,
    load_checkpoint,
    policy_from_checkpoint,
    upgrade_legacy,
)

log = logging.getLogger(__name__)

COMPARED = ("localiser", "map", "reward")
TRAINED_SECTIONS = ("env", "map", "localiser", "reward", "agent")  # what a policy depends on
DEFAULT_AGENT_OPTION = "dqn"  # conf/config.yaml's agent
NOT_INHERITED = ("hydra", "resume", "checkpoint")  # training overrides an evaluation does not take over


def training_overrides(checkpoint: str) -> list[str] | None:
    """The overrides the checkpoint's training run was started with, None outside a Hydra run dir."""
    saved = run_dir_of(checkpoint) / ".hydra" / "overrides.yaml"
    if not saved.is_file():
        return None
    return [o for o in yaml.safe_load(saved.read_text()) or [] if override_root(o) not in NOT_INHERITED]


def run_dir_of(checkpoint: str) -> Path:
    """The training run dir of a run dir or of a checkpoint file in it (or in its ``checkpoints/``)."""
    path = Path(checkpoint)
    return path if path.is_dir() else path.parent.parent if path.parent.name == "checkpoints" else path.parent


def training_searchpath(checkpoint: str) -> list[str]:
    """The config search path the training run used (its ``.hydra/hydra.yaml``): a user's own
    options (``hydra.searchpath=[pkg://...]``) are found again without naming them."""
    saved = run_dir_of(checkpoint) / ".hydra" / "hydra.yaml"
    if not saved.is_file():
        return []
    return list((yaml.safe_load(saved.read_text()) or {}).get("hydra", {}).get("searchpath") or [])


def run_agent_option(overrides: list[str]) -> str:
    """The ``agent`` option a training run's overrides selected (the default one without)."""
    chosen = [override_value(o) for o in overrides if override_key(o) == "agent"]
    return chosen[-1] if chosen else DEFAULT_AGENT_OPTION


def evaluation_config(cfg: DictConfig, given: list[str], searchpath: list[str]) -> tuple[DictConfig, list[str]]:
    """The evaluate command's config recomposed on top of the training run's overrides, with the
    training run's search path and the command's: ``given``, the command's own overrides, and
    ``searchpath``, its search path (inside the command's Hydra app, whose ``compose`` this uses)."""
    inherited = training_overrides(cfg.checkpoint)
    if inherited is None:  # a checkpoint outside its run dir: the config it stores
        return with_stored_config(cfg, given)
    if not inherited:
        return cfg, []
    mine = {override_key(o) for o in given}
    if "agent" in mine and run_agent_option(given) != run_agent_option(inherited):
        raise CheckpointError(
            f"agent={run_agent_option(given)} does not match the agent the checkpoint was trained with "
            f"(agent={run_agent_option(inherited)}, checkpoint={cfg.checkpoint}): drop agent= to evaluate it"
        )
    inherited = [o for o in inherited if override_key(o) not in mine]
    log.info("training run's overrides taken over: %s", " ".join(inherited))
    searchpath = list(dict.fromkeys([*training_searchpath(cfg.checkpoint), *searchpath]))
    extra = [f"hydra.searchpath=[{','.join(searchpath)}]"] if searchpath else []
    try:
        composed = compose(config_name="evaluate", overrides=[*inherited, *given, *extra])
    except HydraException as err:  # an inherited override this command's config cannot take
        raise ConfigError(f"the training run's config does not compose here: {str(err).splitlines()[0]}") from None
    return validate(composed), inherited


def with_stored_config(cfg: DictConfig, given: list[str]) -> tuple[DictConfig, list[str]]:
    """``cfg`` with each section the policy was trained in (:data:`TRAINED_SECTIONS`) taken from the
    config the checkpoint stores, unless this command chose that section's option (``map=corridor``);
    this command's own keys in a taken section (``env.max_steps=40``) are applied on top. For a
    checkpoint copied out of its run dir, which has no ``.hydra/overrides.yaml`` beside it."""
    stored = load_checkpoint(cfg.checkpoint, "cpu", prefer=BEST)["config"]
    chosen = {override_key(o) for o in given}
    taken = [section for section in TRAINED_SECTIONS if section in stored and section not in chosen]
    out = cfg.copy()
    with open_dict(out):
        for section in taken:  # the typed root section takes the stored values, a component its whole node
            if section == "env":
                out.env.merge_with(stored["env"])
            else:
                out[section] = stored[section]
        for override in given:  # this command's keys win inside the taken sections
            parsed = parse_override(override)
            if parsed.key_or_group.split(".")[0] in taken and "." in parsed.key_or_group:
                OmegaConf.update(out, parsed.key_or_group, parsed.value(), force_add=True)
    log.info("%s holds no run dir: its stored config taken for %s", cfg.checkpoint, ", ".join(taken))
    return validate(out), [f"{section} (stored in the checkpoint)" for section in taken]


def trained_with(checkpoint_config: dict, cfg: DictConfig) -> list[str]:
    """The config sections where evaluation differs from training, as readable lines."""
    lines = []
    for section in COMPARED:
        trained = checkpoint_config.get(section, {}).get("_target_", "?").rsplit(".", 1)[-1]
        now = cfg[section].get("_target_", "?").rsplit(".", 1)[-1]
        if trained != now:
            lines.append(f"{section}: trained with {trained}, evaluated with {now}")
    return lines


def load_for_evaluation(cfg: DictConfig, device, planner: bool, agent_given: bool = False):
    """The policy to evaluate, what metrics.json records of where it came from, and the
    :class:`~failsafe_nav.pipeline.RunParts` its chain is built from (None for a planner): an oracle
    planner built from ``cfg.agent``, or the greedy policy of ``cfg.checkpoint``, rebuilt by the
    agent class that trained it and sized from the chain's specs. An ``agent=`` of this command
    (``agent_given``) must be that agent; otherwise ``cfg.agent`` becomes the checkpoint's (its env
    transforms join the chain)."""
    if planner:
        policy = build_from(cfg.agent)
        return policy, {"agent": cfg.agent.name, "planner": True, "oracle": capabilities_of(policy).privileged}, None
    try:
        state = load_checkpoint(cfg.checkpoint, "cpu", prefer=BEST)
    except (FileNotFoundError, RuntimeError, EOFError) as err:
        raise CheckpointError(f"checkpoint={cfg.checkpoint}: {short_reason(err)}") from None
    state = upgrade_legacy(state)
    if agent_given:
        check_agent(state, cfg.agent, f"checkpoint={cfg.checkpoint}")
    elif agent_target(cfg.agent) != state["agent_class"]:
        with open_dict(cfg):
            cfg.agent = OmegaConf.create(state["config"]["agent"])
    for line in trained_with(state.get("config", {}), cfg):
        log.info(line)
    parts = run_parts(cfg)  # after the agent is known: its env transforms join the chain
    probe = parts.env(num_envs=1, device=device)  # the policy is sized from the chain's specs
    try:
        policy = policy_from_checkpoint(state, env=probe, device=device)
    except ValueError as err:
        raise CheckpointError(f"checkpoint={cfg.checkpoint}: {short_reason(err)}") from None
    return policy, {"checkpoint": str(cfg.checkpoint)}, parts
