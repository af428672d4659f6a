"""A start-up estimate of the memory a configuration needs, so that one too large for this machine
is refused in one line (naming the keys that drive it) instead of failing in torch's allocator."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig

from failsafe_nav.arguments import ConfigError
from failsafe_nav.localisation import Localiser
from failsafe_nav.localisation.base import landmark_slots
from failsafe_nav.pipeline import run_parts
from failsafe_nav.training.teacher import LABEL_BYTES
from failsafe_nav.training.validation import validation_env_count

# the update's temporaries (resampling gathers, proposals, Joseph-form products) hold about this
# many copies of the filter's state at once
WORKING_COPIES = 3
GB = 1e9
# per landmark slot and env: its position (2 float32) and mask, the scan's range, bearing and
# visibility, and the binning's per-slot temporaries
SLOT_BYTES = 32
# one stacked step of an evaluation rollout per env (evaluation/rollout.py): about 30 floats of pose,
# belief, goal and flags, plus a visibility byte per landmark slot
ROLLOUT_STEP_BYTES = 128


@dataclass
class MemoryPart:
    what: str
    bytes: float
    keys: str  # the config keys that drive it


def available_bytes() -> float | None:
    """``MemAvailable`` of /proc/meminfo; None where the system does not say."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return float(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def estimate(cfg: DictConfig, run=None) -> list[MemoryPart]:
    """The large allocations of a training run of ``cfg`` (bytes, an estimate); ``run``, the run's
    :class:`~failsafe_nav.pipeline.RunParts`, when the caller has them."""
    run = run or run_parts(cfg)
    carried = LABEL_BYTES if cfg.get("teacher") else 0  # a teacher's label with every stored frame
    agent = [MemoryPart(*part) for part in run.agent_class.memory_parts(cfg, carried)] if run.agent_class else []
    return [*agent, *env_parts(cfg, run)]


def env_parts(cfg: DictConfig, run=None) -> list[MemoryPart]:
    """The filter state and the simulator's landmark slots of the training, validation and
    evaluation envs (bytes, an estimate); ``run``, the run's :class:`~failsafe_nav.pipeline.RunParts`,
    when the caller has them."""
    run = run or run_parts(cfg)
    parts = []
    validation = validation_env_count(cfg, run.map_generator)  # per family with train.select_by
    envs = cfg.env.num_envs + max(validation, cfg.eval.episodes)
    per_family = (
        "" if validation == cfg.train.validation_episodes else f" x families of train.select_by={cfg.train.select_by}"
    )
    env_keys = (
        f"env.num_envs={cfg.env.num_envs} + max(train.validation_episodes={cfg.train.validation_episodes}"
        f"{per_family}, eval.episodes={cfg.eval.episodes}) = {envs} envs"
    )
    cls = run.localiser_class
    if getattr(cls, "RUNTIME_STATE", ()):
        what, per_env, keys = cls.memory_per_env(cfg) or measured_state(run)
        parts.append(MemoryPart(what, WORKING_COPIES * envs * per_env, f"{keys} x {env_keys}"))
    slots = landmark_slots(cfg)
    parts.append(
        MemoryPart(
            "the simulator's landmark slots",
            WORKING_COPIES * envs * slots * SLOT_BYTES,
            f"{slots} slots per env (the map's max_landmarks) x {env_keys}",
        )
    )
    episodes = max(cfg.train.validation_episodes, cfg.eval.episodes)
    parts.append(
        MemoryPart(
            "an evaluation rollout's stacked steps",
            episodes * cfg.env.max_steps * (ROLLOUT_STEP_BYTES + slots),
            f"max(train.validation_episodes, eval.episodes)={episodes} x env.max_steps={cfg.env.max_steps} steps",
        )
    )
    return parts


def measured_state(run) -> tuple[str, float, str]:
    """The bytes per env of a localiser without a formula (``memory_per_env``): its declared state
    (``RUNTIME_STATE``) measured on a one-env chain of the run's parts after a reset."""
    import torch

    cls = run.localiser_class
    env = run.env(num_envs=1, device="cpu")
    env.reset()
    localiser = next(t for t in env.transform if isinstance(t, Localiser))
    declared = localiser.declared_state().values()
    size = float(sum(v.numel() * v.element_size() for v in declared if isinstance(v, torch.Tensor)))
    return cls.__name__, size, "its declared RUNTIME_STATE"


def check_memory(cfg: DictConfig, available: float | None = None, run=None) -> None:
    """Refuse a configuration whose estimate exceeds the memory available (one line: the total,
    each part with its keys, and what is available)."""
    available = available_bytes() if available is None else available
    if available is None:
        return
    parts = estimate(cfg, run)
    total = sum(p.bytes for p in parts)
    if total <= available:
        return
    detail = "; ".join(f"{p.what} {p.bytes / GB:.1f} GB ({p.keys})" for p in parts if p.bytes >= 0.01 * total)
    raise ConfigError(
        f"this configuration needs about {total / GB:.1f} GB of memory, more than the {available / GB:.1f} GB "
        f"available: {detail}"
    )


def check_device_memory(cfg: DictConfig, device, free: float | None = None) -> None:
    """On a GPU, refuse a configuration whose envs' filter state (the estimate's localiser part)
    exceeds the device's ``free`` memory (asked of the device when not given), in one line."""
    import torch

    if torch.device(device).type != "cuda" and free is None:
        return
    free = float(torch.cuda.mem_get_info(device)[0]) if free is None else free
    parts = env_parts(cfg)
    need = sum(p.bytes for p in parts)
    if need > free:
        detail = "; ".join(f"{p.what} {p.bytes / GB:.1f} GB ({p.keys})" for p in parts)
        raise ConfigError(
            f"the envs need about {need / GB:.1f} GB of {device} memory, "
            f"more than the {free / GB:.1f} GB free: {detail}"
        )
