"""Continuing a run from its ``latest.pt``: named with ``resume=RUN_DIR``, or found in the output dir
of a rerun (a cluster job requeued after preemption, the same multirun started again)."""

from __future__ import annotations

import json
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from failsafe_nav.arguments import import_class, schema_of
from failsafe_nav.config.overrides import override_key, without_keys
from failsafe_nav.config.schema import COMPONENT_GROUPS, Config
from failsafe_nav.reporting.run_folder import METRICS
from failsafe_nav.training.checkpoint import (
    LATEST,
    CheckpointError,
    check_format,
    checkpoint_dir,
    load_checkpoint,
    resolve_checkpoint,
)


class AnotherRun(CheckpointError):
    """The output dir holds another run: refused, and nothing is written there (a sweep job's
    ``error.txt`` in it would mark that run as failed and hide it from a report)."""

    writes_nothing = True


# what may differ between a run and its continuation; everything else is the run's own config
RESUMABLE_OVERRIDES = ("train.total_frames", "train.progress_bar")
# the exceptions to the rule that a new key's default keeps the old behaviour: what a run that
# predates the key did, where the default now does otherwise (a faster kernel that rounds otherwise).
# Such a run continues with this value, and a run at another value is not that run.
PREDATED_VALUES = {"agent.adam": "foreach"}


def load_resumable(run_dir: str | Path, what: str) -> dict:
    """The full training state of ``run_dir``'s ``latest.pt`` (``what`` names it in errors)."""
    try:
        state = load_checkpoint(run_dir, "cpu", prefer=LATEST)
    except (FileNotFoundError, CheckpointError) as err:
        raise CheckpointError(f"{what}: {err}") from None
    check_format(state, resolve_checkpoint(run_dir, LATEST))
    if "resume" not in state:
        raise CheckpointError(f"{what}: its latest.pt holds weights only, not a resumable training state")
    return state


def flatten(tree: dict, prefix: str = "") -> dict[str, object]:
    out = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        out.update(flatten(value, name + ".") if isinstance(value, dict) else {name: value})
    return out


def defaults_of(schema) -> dict:
    """A schema dataclass's defaults as a plain nested dict (the root :class:`Config`, or a component's)."""
    return OmegaConf.to_container(OmegaConf.structured(schema))


def schema_defaults(config: dict) -> dict[str, object]:
    """Every leaf's default under this code, flat: the root schema's for the root sections (env,
    train, eval, ...) and, for a component group naming its class (``agent._target_``), the class's
    for its own arguments. A nested component's arguments (a map's components) have none here."""
    defaults = flatten(defaults_of(Config))
    for group in COMPONENT_GROUPS:
        node = config.get(group)
        target = node.get("_target_") if isinstance(node, dict) else None
        schema = schema_of(import_class(target, f"{group}._target_")) if isinstance(target, str) else None
        if schema is not None:
            defaults.update(flatten(defaults_of(schema), f"{group}."))
    return defaults


def config_differences(saved: dict, current: dict) -> list[str]:
    """``key: saved -> current`` for every leaf that differs, ignoring RESUMABLE_OVERRIDES and the
    keys the saved run predates that hold their default now: an option added to the code keeps the
    old behaviour at its default (the project's rule for new keys), so the same run continues."""
    a, b = flatten(saved), flatten(current)
    added = set(b) - set(a)
    defaults = schema_defaults(current) if added else {}
    before = {k: PREDATED_VALUES.get(k, defaults[k]) for k in added if k in defaults}  # what the saved run did
    return [
        f"{k}: {saved_value(k, a, before)} -> {b.get(k)!r}"
        for k in sorted(set(a) | set(b))
        if k not in RESUMABLE_OVERRIDES and a.get(k) != b.get(k) and not (k in before and b[k] == before[k])
    ]


def saved_value(key: str, saved: dict, before: dict) -> str:
    if key in saved or key not in before:
        return repr(saved.get(key))
    return f"absent (the run took {before[key]!r})"


def with_new_keys(saved: dict) -> DictConfig:
    """``saved`` (a run's stored config) with the root keys it predates at their defaults, so that
    the code reads every key it knows (a component's missing arguments take its class's defaults
    when it is built, but those of :data:`PREDATED_VALUES`: what the run did)."""
    merged = OmegaConf.merge(OmegaConf.create(defaults_of(Config)), OmegaConf.create(saved))
    known, present = schema_defaults(saved), flatten(saved)
    for key, value in PREDATED_VALUES.items():
        if key in known and key not in present:
            OmegaConf.update(merged, key, value, force_add=True)
    return merged


def resume_config(cfg: DictConfig, overrides: list[str]) -> tuple[DictConfig, dict]:
    """The config and state of the run dir ``cfg.resume`` with the allowed ``overrides`` applied;
    any other override is an error."""
    given = without_keys(overrides, ["resume"])
    refused = without_keys(given, RESUMABLE_OVERRIDES)
    if refused:
        raise CheckpointError(
            f"resume={cfg.resume} continues that run's own config; only {', '.join(RESUMABLE_OVERRIDES)} "
            f"may change (got {' '.join(refused)})"
        )
    state = load_resumable(cfg.resume, f"resume={cfg.resume}")
    saved = with_new_keys(state["config"])
    for key in RESUMABLE_OVERRIDES:
        if any(override_key(o) == key for o in given):
            OmegaConf.update(saved, key, OmegaConf.select(cfg, key))
    return saved, state


def existing_run(cfg: DictConfig, output_dir: str | Path) -> dict | None:
    """The state to continue from when ``output_dir`` already holds this run (same config up to
    RESUMABLE_OVERRIDES); None when it holds none. A different run there is an error: it is never
    overwritten."""
    if not (checkpoint_dir(output_dir) / LATEST).is_file():
        return None
    state = load_resumable(output_dir, f"output dir {output_dir}")
    current = OmegaConf.to_container(cfg, resolve=True)
    differences = config_differences(state["config"], current)
    if differences:
        raise AnotherRun(
            f"output dir {output_dir} holds another run ({len(differences)} config difference(s), first "
            f"{differences[0]}): choose a new output dir, or continue it with resume={output_dir}"
        )
    return state


def finished_summary(run_dir: Path, frames: int) -> dict | None:
    """The summary in ``run_dir``'s ``metrics.json`` when it evaluates the checkpoint of ``frames``
    (a finished run started again, as the same sweep rerun for more seeds; its config is this run's,
    :func:`existing_run` checks that), else None (stopped before or during its held-out evaluation,
    or the file is unreadable): then the evaluation runs again."""
    try:
        stored = json.loads((Path(run_dir) / METRICS).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(stored, dict) or stored.get("train_frames") != frames:
        return None
    stored.pop("config", None)
    return stored
