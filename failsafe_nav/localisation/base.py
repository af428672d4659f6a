"""The localiser interface: a TorchRL transform that writes ``pose_estimate``, its
``pose_covariance`` and ``pose_uncertainty``."""

from __future__ import annotations

import abc

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import Transform

from failsafe_nav.arguments import ConfigError, build_from
from failsafe_nav.localisation.finite import INPUT_CAUSE, NUMERIC_INPUTS, OUTPUT_CAUSE, FiniteGuard, check_finite
from failsafe_nav.localisation.uncertainty import position_uncertainty
from failsafe_nav.sim.env import reset_rows

MEASUREMENT_KEYS = ("odometry", "landmark_range", "landmark_bearing", "landmark_visible")


def raise_if_nonfinite(env) -> None:
    """Raise what every localiser of ``env`` (a TransformedEnv) has recorded as non-finite."""
    transforms = getattr(env, "transform", ())
    for transform in transforms if hasattr(transforms, "__iter__") else (transforms,):
        if isinstance(transform, Localiser):
            transform.raise_if_nonfinite()


def localiser_of(env) -> Localiser | None:
    """The localiser of ``env`` (a TransformedEnv), None where its chain has none."""
    return next((t for t in env.transform if isinstance(t, Localiser)), None)


def landmark_slots(cfg) -> int:
    """Landmark slots per env: the localiser's ``max_landmarks`` if set, else the map generator's."""
    configured = int(cfg.localiser.get("max_landmarks", 0) or 0)
    if configured:
        return configured

    return int(build_from(cfg.map).max_landmarks)


class Localiser(Transform, abc.ABC):
    """Estimates the robot pose (x m, y m, heading rad) and how sure it is, from what the robot senses.

    Subclasses implement :meth:`initialise` (re-initialise the given rows at a known start pose),
    :meth:`update` (one step from odometry and measurements) and :meth:`outputs` (``pose_estimate``
    (B, 3) and ``pose_covariance`` (B, 3, 3) of x m, y m, heading rad, plus their extra outputs
    declared by :meth:`extra_specs`). Every localiser writes ``pose_uncertainty`` (B, 1, m: sqrt of
    the trace of the position block of the covariance) from that covariance. The map frame is
    anchored at the start pose, which every robot knows.

    **State.** A localiser names the attributes that make up its per-env state in
    ``RUNTIME_STATE``: tensors with the env batch first, and ``torch.Generator`` streams. That
    declaration drives the rest: a reset re-initialises only the rows being reset once the declared
    tensors hold a row per env (:meth:`holds_state_for`; :meth:`allocate` creates them); checkpoints
    save and restore exactly those attributes (``training/snapshot.py``), so a resumed run continues
    bit for bit; :meth:`reseed` restarts the declared generators; and the memory check measures the declared tensors
    (:meth:`memory_per_env`) unless the class gives a formula of its own.
    """

    RUNTIME_STATE: tuple[str, ...] = ()
    out_key = "pose_estimate"
    covariance_key = "pose_covariance"
    uncertainty_key = "pose_uncertainty"

    @classmethod
    def check_option(cls, node, cfg, key: str) -> None:
        """A localiser's own map (``max_landmarks`` > 0) must hold every landmark the training map
        can show: fewer slots leave true landmarks unmapped however good the filter."""
        capacity = node.get("max_landmarks", 0) or 0
        if key != "localiser" or not capacity:
            return
        shown = [cfg.map.get("max_landmarks")]
        shown += [c.get("max_landmarks") for c in (cfg.map.get("components") or {}).values()]
        shown = [n for n in shown if isinstance(n, int)]
        if shown and capacity < max(shown):
            raise ConfigError(
                f"localiser.max_landmarks={capacity} is below the {max(shown)} landmarks the map can show "
                f"(map.max_landmarks): raise it, or 0 for one map slot per landmark slot"
            )

    def __init__(self):
        super().__init__(
            in_keys=list(MEASUREMENT_KEYS),
            out_keys=[self.out_key, self.covariance_key, self.uncertainty_key, *self.extra_specs()],
        )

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

    def estimated_landmark_spread(self) -> torch.Tensor | None:
        """Each slot of :meth:`estimated_landmarks`' map: its position's largest standard deviation
        (B, M) in m (the filter's own marginal), where the localiser keeps a map."""
        return None

    @classmethod
    def keeps_map(cls) -> bool:
        """Whether the class overrides :meth:`estimated_landmarks` (``env.observe_map`` reads that map;
        without one it keeps a map of sightings itself)."""
        return cls.estimated_landmarks is not Localiser.estimated_landmarks

    def belief(self, tensordict: TensorDictBase | None) -> dict[str, torch.Tensor]:
        """:meth:`outputs` plus ``pose_uncertainty`` (B, 1, m) computed from ``pose_covariance``."""
        outputs = self.outputs(tensordict)
        outputs[self.uncertainty_key] = position_uncertainty(outputs[self.covariance_key])
        return outputs

    @property
    def finite_guard(self) -> FiniteGuard:
        """Non-finite inputs and outputs, recorded on the device, raised by :meth:`raise_if_nonfinite`."""
        if getattr(self, "_finite_guard", None) is None:
            causes = {key: INPUT_CAUSE for key in NUMERIC_INPUTS}
            causes.update({self.out_key: OUTPUT_CAUSE, self.covariance_key: OUTPUT_CAUSE})
            self._finite_guard = FiniteGuard(type(self).__name__, causes)
        return self._finite_guard

    def raise_if_nonfinite(self) -> None:
        """Raise :class:`NonFiniteInputError` for the first non-finite input or output since the
        last call (one host read); the trainer calls it before a batch reaches the replay buffer."""
        self.finite_guard.raise_if_any()

    def _write(self, tensordict: TensorDictBase) -> TensorDictBase:
        for key, value in self.belief(tensordict).items():
            tensordict.set(key, value)
        return tensordict

    def allocate(self, batch: int, tensordict: TensorDictBase, device) -> None:  # noqa: B027  (optional hook)
        """Create the declared state for ``batch`` rows on ``device``, shaped from the reset's
        ``tensordict`` (its scan); :meth:`start` calls it where no state of that batch exists yet,
        then :meth:`initialise` fills every row. A localiser without state needs none."""

    def start(self, rows: torch.Tensor, start_pose: torch.Tensor, tensordict: TensorDictBase) -> None:
        """Start ``rows`` at ``start_pose`` (what a reset does): the state allocated first where
        none of this batch exists (:meth:`allocate`), then :meth:`initialise`."""
        batch = tensordict.batch_size[0]
        if not self.holds_state_for(batch):
            self.allocate(batch, tensordict, start_pose.device)
        self.initialise(rows, start_pose, tensordict)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        batch = tensordict_reset.batch_size[0]
        rows = reset_rows(tensordict, batch) if self.holds_state_for(batch) else None
        if rows is None:
            rows = torch.arange(batch, device=tensordict_reset.device)
        self.raise_if_nonfinite()  # a reset reads anyway: report what the steps since the last check saw
        check_finite(tensordict_reset, ("pose",), f"{type(self).__name__} reset")
        self.start(rows, tensordict_reset.get("pose")[rows], tensordict_reset)
        self._initialised_batch = batch
        self._write(tensordict_reset)
        check_finite(
            tensordict_reset, (self.out_key, self.covariance_key), f"{type(self).__name__} reset", OUTPUT_CAUSE
        )
        return tensordict_reset

    def declared_state(self) -> dict[str, object]:
        """The attributes ``RUNTIME_STATE`` names, by name (None where not yet set)."""
        return {name: getattr(self, name, None) for name in self.RUNTIME_STATE}

    def holds_state_for(self, batch: int) -> bool:
        """Whether state exists for a batch of ``batch`` rows (else the first reset sets up all rows):
        every declared tensor has ``batch`` rows (true after a checkpoint restored them too).

        A localiser that declares no tensors is judged by the batch it last initialised, so it is
        still re-initialised only in the rows that reset: answering False would put every env back
        at its true pose whenever any env resets, a silent ground-truth leak."""
        tensors = [value for value in self.declared_state().values() if isinstance(value, torch.Tensor)]
        if tensors:
            return all(value.ndim > 0 and value.shape[0] == batch for value in tensors)
        return getattr(self, "_initialised_batch", None) == batch

    def reseed(self, seed: int) -> None:
        """Restart every declared random stream (``torch.Generator`` in ``RUNTIME_STATE``) from ``seed``."""
        for value in self.declared_state().values():
            if isinstance(value, torch.Generator):
                value.manual_seed(int(seed))

    @classmethod
    def memory_per_env(cls, cfg) -> tuple[str, float, str] | None:
        """(what, bytes per env, the keys that drive it) of the state for config ``cfg``, for the
        start-up memory check, where a config parameter scales it (particles, map slots); None lets
        the check measure the declared state on a one-env chain."""
        return None

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        self.update(next_tensordict)
        self._write(next_tensordict)
        # inputs and outputs recorded on the device, not read back: a read here would sync every step on a GPU
        self.finite_guard.note(next_tensordict)
        return next_tensordict

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._write(next_tensordict)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        batch = observation_spec.shape
        device = observation_spec.device
        observation_spec[self.out_key] = Unbounded((*batch, 3), device=device)
        observation_spec[self.covariance_key] = Unbounded((*batch, 3, 3), device=device)
        observation_spec[self.uncertainty_key] = Unbounded((*batch, 1), device=device)
        for key, spec in self.extra_specs().items():
            observation_spec[key] = spec.expand(*batch, *spec.shape).to(device)
        return observation_spec
