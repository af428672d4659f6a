"""What the robot has mapped beyond its sensor: the localiser's own landmarks, binned as the scan is.

The information-fair planner (``agent=seen_map_planner``) plans on the localiser's map; the paper's
74-d state shows only what the sensor sees now (5 m). With ``env.observe_map`` the policy gets the
rest of what the robot knows: every landmark of the localiser's map (its estimated positions,
:meth:`~failsafe_nav.localisation.base.Localiser.estimated_landmarks`) farther than the sensor range
from the believed pose, in the believed robot frame, binned by bearing like the scan, with the
filter's own spread of each. Under a localiser that keeps no map (ground truth, dead reckoning) the
map is what the planner builds there: each landmark slot's sightings projected through the believed
pose and averaged (:func:`sighted_positions`), with the belief's mean position spread at those
sightings. Nothing here is privileged: the map, the pose and the spreads are the robot's beliefs
(tests/test_mapped_landmarks.py).
"""

from __future__ import annotations

import weakref

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import Compose, Transform

from failsafe_nav.localisation.base import Localiser
from failsafe_nav.localisation.uncertainty import position_std
from failsafe_nav.sim.env import reset_rows
from failsafe_nav.sim.kinematics import wrap_angle
from failsafe_nav.transforms.binning import bearing_bins, bin_landmarks

MAP_ENTRIES_PER_BIN = 3  # nearest mapped distance, mapped count, smallest spread


def sighted_positions(tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
    """Where this step's scan puts each landmark slot, seen from the believed pose: (B, L, 2) m and
    the slots seen (B, L) bool (the sensor's own association: one reading per landmark slot)."""
    pose = tensordict.get("pose_estimate")  # (B, 3)
    reach = tensordict.get("landmark_range")  # (B, L) m
    angle = pose[:, 2:3] + tensordict.get("landmark_bearing")  # (B, L) rad, world frame
    offset = torch.stack([reach * torch.cos(angle), reach * torch.sin(angle)], -1)
    return pose[:, None, :2] + offset, tensordict.get("landmark_visible").bool()


def add_sightings(
    sums: torch.Tensor,
    counts: torch.Tensor,
    spreads: torch.Tensor,
    tensordict: TensorDictBase,
    new_episode: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A map of sightings, one step on: each landmark slot's summed sighted positions ``sums`` (B, L,
    2) m, its sightings ``counts`` (B, L) and the summed position spread of the belief at them
    ``spreads`` (B, L) m, with the rows of ``new_episode`` (B,) bool started anew and this step's
    scan added (:func:`sighted_positions`). Zeros of the scan's shape replace sums of another (the
    first step). The running mean ``sums / counts`` is the map a localiser without one gives the
    seen-map planner and ``env.observe_map``."""
    seen_at, seen = sighted_positions(tensordict)
    if counts.shape != seen.shape or counts.device != seen.device:
        sums, counts = torch.zeros_like(seen_at), torch.zeros(seen.shape, dtype=seen_at.dtype, device=seen.device)
        spreads = torch.zeros_like(counts)
    fresh = new_episode[:, None]
    seen = seen.to(seen_at.dtype)
    sums = torch.where(fresh[..., None], 0.0, sums) + seen_at * seen[..., None]
    counts = torch.where(fresh, 0.0, counts) + seen
    spreads = torch.where(fresh, 0.0, spreads) + position_std(tensordict.get("pose_covariance")) * seen
    return sums, counts, spreads


def map_observation(
    means: torch.Tensor,
    known: torch.Tensor,
    spread: torch.Tensor,
    pose: torch.Tensor,
    n_bins: int,
    sensor_range: float,
    map_range: float,
    spread_scale: float,
) -> torch.Tensor:
    """(B, 3 n_bins) from the localiser's map (``means`` (B, M, 2) m, ``known`` (B, M) bool, ``spread``
    (B, M) m) seen from the believed ``pose`` (B, 3): per bearing bin (bins as
    :func:`~failsafe_nav.transforms.binning.bin_landmarks`'), over the known landmarks farther than
    ``sensor_range`` m, the nearest one's distance / ``map_range`` (clipped to 1; 1 where none), their
    count, and the smallest spread / ``spread_scale`` (clipped to 1; 1 where none: nothing known)."""
    delta = means - pose[:, None, :2]
    distance = torch.linalg.vector_norm(delta, dim=-1)
    bearing = wrap_angle(torch.atan2(delta[..., 1], delta[..., 0]) - pose[:, 2:3])
    beyond = known & (distance > sensor_range)
    out = torch.empty(means.shape[0], MAP_ENTRIES_PER_BIN * n_bins, dtype=means.dtype, device=means.device)
    bin_landmarks(distance, bearing, beyond, n_bins, map_range, normalise=True, out=out[:, : 2 * n_bins])
    spreads = torch.where(beyond, spread.div(spread_scale).clamp_max(1.0), 1.0)
    out[:, 2 * n_bins :].fill_(1.0).scatter_reduce_(1, bearing_bins(bearing, n_bins), spreads, "amin")
    return out


class MappedLandmarkBinning(Transform):
    """Appends :func:`map_observation` (3 ``n_bins`` entries) to ``observation``; sits after
    :class:`~failsafe_nav.transforms.binning.LandmarkBinning` and after the localiser whose map it
    reads (found in the chain on first use). Under a localiser without a map of its own it keeps
    the sightings map itself (``RUNTIME_STATE``, so a resumed run continues it exactly).

    Args:
        n_bins: bearing bins (the scan's, 36).
        sensor_range: m; mapped landmarks nearer than this are left to the scan.
        map_range: m; distances are divided by it and clipped to 1.
        spread_scale: m; spreads are divided by it and clipped to 1 (``env.uncertainty_scale``).
    """

    RUNTIME_STATE = ("sighting_sum", "sighting_count", "sighting_spread")

    def __init__(self, n_bins: int = 36, sensor_range: float = 5.0, map_range: float = 20.0, spread_scale: float = 1.0):
        super().__init__(in_keys=["observation", "pose_estimate"], out_keys=["observation"])
        self.n_bins, self.sensor_range = int(n_bins), float(sensor_range)
        self.map_range, self.spread_scale = float(map_range), float(spread_scale)
        self.forget_localiser()
        # without a localiser map, per env and landmark slot: sum of sighted positions (m), sightings,
        # sum of the belief's position std at them (m); grown to the scan's slots on first use
        self.sighting_sum = torch.zeros(0, 0, 2)
        self.sighting_count = torch.zeros(0, 0)
        self.sighting_spread = torch.zeros(0, 0)

    def forget_localiser(self) -> None:
        """Look the localiser up again on next use (a new chain). Kept outside the module's
        attributes: an ``nn.Module`` attribute would make the localiser a submodule of this one."""
        self.__dict__["_found_localiser"] = None

    def set_container(self, container) -> None:
        self.forget_localiser()
        super().set_container(container)

    def reset_parent(self) -> None:
        self.forget_localiser()
        super().reset_parent()

    def clone(self):
        copied = super().clone()  # TorchRL's clone copies the instance dict: the lookup must not travel
        copied.forget_localiser()
        return copied

    @property
    def localiser(self) -> Localiser | None:
        """The chain's localiser where it keeps a map, else None (the sightings map is used)."""
        found = self.__dict__.get("_found_localiser")
        if found is None:
            # the env's own transforms, not ``self.parent``'s: TorchRL's parent holds clones, whose
            # state a filter that reassigns its tensors (resampling) would leave behind
            env = self.container  # the TransformedEnv, through any Compose
            chain = getattr(env, "transform", None) if env is not None else None
            siblings = list(chain) if isinstance(chain, Compose) else []
            before = siblings[: [t is self for t in siblings].index(True)] if self in siblings else siblings
            chain = [t for t in before if isinstance(t, Localiser)]
            keeper = chain[0] if chain and type(chain[0]).keeps_map() else None
            found = (weakref.ref(keeper) if keeper is not None else None,)
            self.__dict__["_found_localiser"] = found
        return found[0]() if found[0] is not None else None

    def sightings_map(self, tensordict: TensorDictBase, fresh: torch.Tensor | None):
        """The running means of each slot's sightings (B, L, 2), known (B, L) and spreads (B, L) m,
        after clearing the rows of ``fresh`` (1-D long; None: none) and adding this step's scan."""
        new_episode = torch.zeros(tensordict.batch_size[0], dtype=torch.bool, device=tensordict.device)
        if fresh is not None:
            new_episode[fresh] = True
        self.sighting_sum, self.sighting_count, self.sighting_spread = add_sightings(
            self.sighting_sum, self.sighting_count, self.sighting_spread, tensordict, new_episode
        )
        count = self.sighting_count.clamp_min(1.0)
        return self.sighting_sum / count[..., None], self.sighting_count > 0, self.sighting_spread / count

    def mapped(self, tensordict: TensorDictBase, fresh: torch.Tensor | None) -> torch.Tensor:
        if self.localiser is not None:
            means, known = self.localiser.estimated_landmarks()
            spread = self.localiser.estimated_landmark_spread()
        else:
            means, known, spread = self.sightings_map(tensordict, fresh)
        pose = tensordict.get("pose_estimate")
        return map_observation(
            means, known, spread, pose, self.n_bins, self.sensor_range, self.map_range, self.spread_scale
        )

    def _append(self, tensordict: TensorDictBase, fresh: torch.Tensor | None) -> TensorDictBase:
        observation = tensordict.get("observation")
        mapped = self.mapped(tensordict, fresh).to(observation.dtype)
        return tensordict.set("observation", torch.cat([observation, mapped], -1))

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._append(next_tensordict, None)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        # every row: the map is the whole batch's (rows.py's gathering does not apply); the rows
        # starting anew lose their sightings first
        batch = tensordict_reset.batch_size[0]
        rows = reset_rows(tensordict, batch)
        fresh = torch.arange(batch, device=tensordict_reset.device) if rows is None else rows
        return self._append(tensordict_reset, fresh)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        size = observation_spec["observation"].shape[-1] + MAP_ENTRIES_PER_BIN * self.n_bins
        observation_spec["observation"] = Unbounded((*observation_spec.shape, size), device=observation_spec.device)
        return observation_spec
