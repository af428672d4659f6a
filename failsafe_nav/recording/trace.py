"""Step-by-step traces of the first evaluation episodes: what recorders and trajectory plots draw."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv

from failsafe_nav.localisation.base import Localiser, localiser_of
from failsafe_nav.localisation.uncertainty import position_nees

FLAGS = ("lost", "collision", "reached_goal", "success", "done", "terminated", "termination")
OPTIONAL_SCALARS = ("pose_uncertainty", "effective_sample_size")


class EpisodeTrace:
    """Records env rows ``0 .. episodes-1`` at the reset (step 0) and after every step.

    ``frames()`` gives arrays with time first, ``(T + 1, K, ...)``: ``pose`` and ``pose_estimate``
    (x m, y m, heading rad), ``visible`` (K, L) bool, ``reward``, the flags of :data:`FLAGS`,
    ``pose_covariance`` (K, 3, 3) and ``position_nees``, ``pose_uncertainty`` (m) and
    ``effective_sample_size`` where the localiser writes them,
    ``particles`` (K, P, 3) and ``estimated_landmarks`` (K, M, 2) with ``estimated_known`` where it
    keeps them. ``static`` holds each episode's ``landmarks`` (K, L, 2), ``landmark_mask``, ``goal``
    (K, 2) and ``bounds`` (K, 4: x_min, y_min, x_max, y_max). ``lengths`` (K,) counts the steps of
    each episode (frames 0 .. length belong to it).
    """

    def __init__(self, episodes: int):
        self.episodes = int(episodes)
        self._frames: list[dict[str, np.ndarray]] = []
        self._stacked: dict[str, np.ndarray] | None = None
        self.static: dict[str, np.ndarray] = {}
        self.lengths = np.zeros(0, dtype=np.int64)
        self._localiser: Localiser | None = None

    def start(self, env: TransformedEnv, td: TensorDictBase) -> None:
        self.episodes = min(self.episodes, env.batch_size[0])
        k = self.episodes
        base = env.base_env
        self.static = {
            "landmarks": base.landmarks[:k].cpu().numpy(),
            "landmark_mask": base.landmark_mask[:k].cpu().numpy(),
            "goal": base.goal[:k].cpu().numpy(),
            "bounds": base.bounds[:k].cpu().numpy(),
        }
        self._localiser = localiser_of(env)
        self._frames = []
        self.lengths = np.zeros(k, dtype=np.int64)
        self._record(td, reward=torch.zeros(env.batch_size[0], 1, device=td.device))

    def step(self, td_next: TensorDictBase, active: torch.Tensor) -> None:
        """The state after a step; ``active`` (B,) marks rows whose episode had not ended before it."""
        self.lengths += active[: self.episodes].cpu().numpy().astype(np.int64)
        self._record(td_next, reward=td_next["reward"])

    def _record(self, td: TensorDictBase, reward: torch.Tensor) -> None:
        k = self.episodes
        frame = {
            "pose": td["pose"][:k],
            "pose_estimate": td["pose_estimate"][:k],
            "visible": td["landmark_visible"][:k],
            "reward": reward[:k, 0],
            **{flag: td[flag][:k, 0] for flag in FLAGS},
            **{key: td[key][:k, 0] for key in OPTIONAL_SCALARS if key in td.keys()},
        }
        if "pose_covariance" in td.keys():
            frame["pose_covariance"] = td["pose_covariance"][:k]
            frame["position_nees"] = position_nees(td["pose_estimate"][:k], td["pose"][:k], td["pose_covariance"][:k])
        if self._localiser is not None:
            particles = self._localiser.particle_poses()
            if particles is not None:
                frame["particles"] = particles[:k]
            estimated = self._localiser.estimated_landmarks()
            if estimated is not None:
                frame["estimated_landmarks"], frame["estimated_known"] = estimated[0][:k], estimated[1][:k]
        self._frames.append({key: value.detach().cpu().numpy().copy() for key, value in frame.items()})
        self._stacked = None

    def frames(self) -> dict[str, np.ndarray]:
        if self._stacked is None:  # stacked once, shared by episode() and save()
            self._stacked = {key: np.stack([frame[key] for frame in self._frames]) for key in self._frames[0]}
        return self._stacked

    def episode(self, index: int) -> dict[str, np.ndarray]:
        """Frames 0 .. length of one episode plus its static arrays (no batch dim)."""
        n = int(self.lengths[index]) + 1
        out = {key: value[:n, index] for key, value in self.frames().items()}
        out.update({key: value[index] for key, value in self.static.items()})
        return out

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        np.savez_compressed(
            path, lengths=self.lengths, **self.frames(), **{f"static_{k}": v for k, v in self.static.items()}
        )
        return path


def load_trace_episode(path: str | Path, index: int = 0) -> dict[str, np.ndarray]:
    """One episode of a saved ``trajectories.npz``, shaped as :meth:`EpisodeTrace.episode`."""
    with np.load(path) as data:
        lengths = data["lengths"]
        if not 0 <= index < len(lengths):
            raise IndexError(f"{path} holds {len(lengths)} traced episodes, not episode {index}")
        n = int(lengths[index]) + 1
        out = {}
        for key in data.files:
            if key == "lengths":
                continue
            if key.startswith("static_"):
                out[key.removeprefix("static_")] = data[key][index]
            else:
                out[key] = data[key][:n, index]
    return out
