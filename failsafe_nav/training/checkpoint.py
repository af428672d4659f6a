"""Checkpoints: written atomically, found from a run dir or a file, and the greedy policy loaded
from one (:func:`load_policy`)."""

from __future__ import annotations

import dataclasses
import io
import os
import shutil
from pathlib import Path

import torch
from omegaconf import OmegaConf, open_dict

from failsafe_nav.agents.base import DEFAULT_AGENT, agent_target, env_sizes_of, learning_agent_class
from failsafe_nav.arguments import CheckpointError, short_reason
from failsafe_nav.pipeline import run_parts
from failsafe_nav.transforms.action_mask import ACTION_MASK

LATEST = "latest.pt"
BEST = "best.pt"
# what a checkpoint's layout is; resume reads this format only (2: packed replay buffer, writer
# state through its state_dict, torchrl.modules.MLP parameter names for the dueling network; 3: the
# agent's class recorded, its state (replay buffer included) under "agent")
FORMAT_VERSION = 3
FORMAT_KEY = "format_version"


class CheckpointWriteError(CheckpointError):
    """A checkpoint that could not be written (a full or read-only disk): the previous one is intact."""


def checkpoint_dir(run_dir: str | Path) -> Path:
    return Path(run_dir) / "checkpoints"


class RecordedFile(io.FileIO):
    """A file that keeps the ``OSError`` of a failed write (a full disk): ``torch.save`` reports it
    as a ``RuntimeError`` that no longer says why."""

    error: OSError | None = None

    def write(self, data):
        try:
            return super().write(data)
        except OSError as err:
            self.error = err
            raise


def save_checkpoint(state: dict, run_dir: str | Path, name: str = LATEST) -> Path:
    """Write ``state`` to ``run_dir/checkpoints/name`` via a temporary file and an atomic rename,
    so a kill during the save never leaves a corrupt checkpoint behind."""
    folder = checkpoint_dir(run_dir)
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / name
    partial = target.with_suffix(target.suffix + ".partial")
    handle = None
    try:
        with RecordedFile(partial, "w") as handle:
            torch.save({FORMAT_KEY: FORMAT_VERSION, **state}, handle)
        os.replace(partial, target)
    except (OSError, RuntimeError) as err:
        failure = handle.error if handle is not None and handle.error else err
        if not isinstance(failure, OSError):
            raise  # not the disk: a bug
        partial.unlink(missing_ok=True)
        kept = f"the previous {name} is intact" if target.exists() else f"no {name} was written before"
        free = shutil.disk_usage(folder).free / 2**20
        raise CheckpointWriteError(
            f"{target} could not be written ({failure.strerror or failure}; {free:.0f} MiB free): {kept}; "
            f"free space, then resume={run_dir}"
        ) from None
    return target


def resolve_checkpoint(path: str | Path, prefer: str = LATEST) -> Path:
    """A checkpoint file, or a run dir's ``prefer`` checkpoint (falling back to the latest)."""
    path = Path(path)
    if path.is_dir():
        for name in dict.fromkeys((prefer, LATEST)):
            candidate = checkpoint_dir(path) / name
            if candidate.is_file():
                return candidate
        raise FileNotFoundError(f"no checkpoint in run dir {path} (expected {checkpoint_dir(path) / LATEST})")
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    return path


def load_checkpoint(path: str | Path, device="cpu", prefer: str = LATEST) -> dict:
    """The state saved in a checkpoint file (or a run dir's ``prefer`` one); an unreadable file (a
    truncated copy, another kind of file) raises :class:`CheckpointError` naming it."""
    file = resolve_checkpoint(path, prefer)
    try:
        state = torch.load(file, map_location=device, weights_only=False)
    except Exception as err:  # noqa: BLE001  (torch.load fails in many ways on a damaged file)
        reason = short_reason(err, 80)  # torch's archive reader says several hundred characters
        raise CheckpointError(
            f"checkpoint {file} is unreadable ({reason}): truncated or not a checkpoint; nothing was changed"
        ) from None
    if not isinstance(state, dict) or "config" not in state:
        raise CheckpointError(f"checkpoint {file} is not a failsafe-nav checkpoint (no config in it)")
    return state


def check_format(state: dict, file: str | Path) -> None:
    """Refuse to resume from a checkpoint of another layout (see :data:`FORMAT_VERSION`)."""
    version = state.get(FORMAT_KEY, 1)
    if version != FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint {file} has format {version}; this failsafe-nav resumes format {FORMAT_VERSION} only "
            "(written by another version): start a new run, or use the version that wrote it"
        )


# train.* keys that format 2 (DQN only) held and that are agent.* keys since
LEGACY_AGENT_KEYS = ("init_random_frames", "updates_per_batch", "checkpoint_replay_buffer", "keep_replay_buffer")


def upgrade_legacy(state: dict) -> dict:
    """A checkpoint written before agents were selectable (format < 3, always DQN), with its config
    in today's layout: ``agent._target_`` set to DQN and DQN's train keys moved to the agent, so
    that its weights load. Its training state stays in the old layout (resume refuses it)."""
    if state.get(FORMAT_KEY, 1) >= 3:
        return state

    saved = state["config"]
    config = {**saved, "agent": dict(saved.get("agent", {})), "train": dict(saved["train"])}
    config["agent"].setdefault("_target_", DEFAULT_AGENT)
    for key in LEGACY_AGENT_KEYS:
        if key in config["train"]:
            config["agent"][key] = config["train"].pop(key)
    return {**state, "config": config, "agent_class": config["agent"]["_target_"]}


def checkpoint_agent(state: dict) -> str:
    """The agent class that wrote ``state``."""
    return state.get("agent_class") or upgrade_legacy(state)["agent_class"]


def check_agent(state: dict, agent_cfg, what: str) -> None:
    """Refuse, in one line naming both, a checkpoint of another agent than ``agent_cfg``'s."""
    saved, asked = checkpoint_agent(state), agent_target(agent_cfg)
    if saved != asked:
        name = state["config"].get("agent", {}).get("name", saved.rsplit(".", 1)[-1])
        raise CheckpointError(
            f"{what} holds a {name} agent ({saved}), not the agent={agent_cfg.get('name', '?')} asked for ({asked}): "
            "drop agent= to evaluate it as it was trained, or give a checkpoint of that agent"
        )


def load_policy(checkpoint_path, env=None, device="cpu"):
    """The greedy actor saved in ``checkpoint_path``, rebuilt by the agent class that trained it,
    in eval mode. A run dir gives its ``best.pt`` (best validation success), else its ``latest.pt``.

    With ``env``, the observation size and action count are checked against it.
    """
    return policy_from_checkpoint(load_checkpoint(checkpoint_path, device, prefer=BEST), env, device)


def policy_from_checkpoint(state: dict, env=None, device="cpu"):
    """The greedy actor of an already loaded checkpoint ``state`` (see :func:`load_policy`), sized
    from the specs of ``env``'s chain, or without one of the chain its run trained in (one env of
    the stored config)."""
    state = upgrade_legacy(state)
    cfg = OmegaConf.create(state["config"])
    if env is None:
        env = run_parts(cfg).env(num_envs=1, device="cpu")
    observation_size, actions = env_sizes_of(env)
    cls = learning_agent_class(cfg.agent, "checkpoint's agent")
    if ACTION_MASK in env.observation_spec.keys():
        # the env's chain carries the safety mask (agent.action_mask on this command): the same
        # weights act behind it, a shield chosen at evaluation
        options = getattr(cls, "config_class", None)
        if options is None or "action_mask" not in {f.name for f in dataclasses.fields(options)}:
            raise ValueError(f"agent.action_mask: the checkpoint's {cls.__name__} cannot act behind the mask")
        with open_dict(cfg):
            cfg.agent.action_mask = True
    actor = cls.make_actor(cfg.agent, observation_size, env.action_spec_unbatched.to(device), device)
    own, saved = actor.state_dict(), state["actor"]
    wrong = [
        (key, list(value.shape), list(own[key].shape))
        for key, value in saved.items()
        if key in own and own[key].shape != value.shape
    ]
    if wrong or set(own) != set(saved):  # a chain of another size (env.n_bins, the velocities), said in one line
        detail = f"its {wrong[0][0]} is {wrong[0][1]}, the chain's {wrong[0][2]}" if wrong else "other parameter names"
        raise ValueError(
            f"the checkpoint's actor does not fit the env's chain (observation size {observation_size}, "
            f"{actions} actions): {detail}"
        )
    actor.load_state_dict(saved)
    return actor.eval()
