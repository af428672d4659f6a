"""The localiser interface: a TorchRL transform that writes ``pose_estimate``."""

from __future__ import annotations

import abc

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import Transform

MEASUREMENT_KEYS = ("odometry", "landmark_range", "landmark_bearing", "landmark_visible")
NUMERIC_INPUTS = ("odometry", "landmark_range", "landmark_bearing")


class NonFiniteInputError(ValueError):
    """NaN or Inf arrived in the localiser's inputs; it is never passed on to the estimate."""


def check_finite(tensordict: TensorDictBase, keys, where: str) -> None:
    """Raise :class:`NonFiniteInputError` naming the key and the env rows that hold NaN or Inf.

    The common case costs one sync: NaN and Inf survive a sum, so only a non-finite total of all
    inputs triggers the search for the culprit.
    """
    values = [tensordict.get(key) for key in keys]
    if bool(torch.isfinite(sum(value.sum() for value in values))):
        return
    for key, value in zip(keys, values):
        finite = torch.isfinite(value)
        if not bool(finite.all()):
            rows = (~finite).reshape(value.shape[0], -1).any(-1).nonzero().squeeze(-1).tolist()
            raise NonFiniteInputError(
                f"{where}: '{key}' holds NaN or Inf in env row(s) {rows[:8]}{' ...' if len(rows) > 8 else ''}; "
                "the simulator or a transform before the localiser produced it"
            )


class Localiser(Transform, abc.ABC):
    """Estimates the robot pose (x m, y m, heading rad) from what the robot senses.

    Subclasses implement :meth:`initialise` (re-initialise the given rows at a known start pose)
    and :meth:`update` (one step from odometry and measurements), and may add outputs via
    :meth:`extra_specs`. State lives in the module, one row per env; only rows being reset are
    re-initialised. The map frame is anchored at the start pose, which every robot knows.
    """

    out_key = "pose_estimate"

    def __init__(self):
        super().__init__(in_keys=list(MEASUREMENT_KEYS), out_keys=[self.out_key, *self.extra_specs()])

    def extra_specs(self) -> dict[str, Unbounded]:
        """Extra per-env outputs: key -> spec with the trailing shape (batch dims are added)."""
        return {}

    @abc.abstractmethod
    def initialise(self, rows: torch.Tensor, start_pose: torch.Tensor, tensordict: TensorDictBase) -> None:
        """Re-initialise the state of ``rows`` (1-D long) at ``start_pose`` (len(rows), 3)."""

    @abc.abstractmethod
    def update(self, tensordict: TensorDictBase) -> None:
        """Advance every row by one step using the measurements in ``tensordict`` (time t+1)."""

    @abc.abstractmethod
    def outputs(self, tensordict: TensorDictBase) -> dict[str, torch.Tensor]:
        """The current estimate: ``pose_estimate`` (B, 3) and the extra outputs."""

    def particle_poses(self) -> torch.Tensor | None:
        """The particle cloud (B, P, 3) for recorders, where the localiser keeps one."""
        return None

    def estimated_landmarks(self) -> tuple[torch.Tensor, torch.Tensor] | None:
        """The localiser's own map, means (B, M, 2) m and known mask (B, M), where it keeps one."""
        return None

    def _write(self, tensordict: TensorDictBase) -> TensorDictBase:
        for key, value in self.outputs(tensordict).items():
            tensordict.set(key, value)
        return tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        batch = tensordict_reset.batch_size[0]
        reset = None if tensordict is None else tensordict.get("_reset", None)
        if reset is None or not self._initialised(batch):
            rows = torch.arange(batch, device=tensordict_reset.device)
        else:
            rows = reset.reshape(batch).nonzero().squeeze(-1)
        check_finite(tensordict_reset, ("pose",), f"{type(self).__name__} reset")
        self.initialise(rows, tensordict_reset.get("pose")[rows], tensordict_reset)
        return self._write(tensordict_reset)

    def _initialised(self, batch: int) -> bool:
        """Whether state exists for a batch of ``batch`` rows (else the first reset sets up all rows)."""
        return False

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        check_finite(next_tensordict, NUMERIC_INPUTS, type(self).__name__)
        self.update(next_tensordict)
        return self._write(next_tensordict)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._write(next_tensordict)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        batch = observation_spec.shape
        device = observation_spec.device
        observation_spec[self.out_key] = Unbounded((*batch, 3), device=device)
        for key, spec in self.extra_specs().items():
            observation_spec[key] = spec.expand(*batch, *spec.shape).to(device)
        return observation_spec
