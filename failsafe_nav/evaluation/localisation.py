"""How well the robot knew where it was: error, NEES and spread of a rollout's beliefs, and its map."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv

from failsafe_nav.evaluation.outcomes import goal_gap
from failsafe_nav.evaluation.rollout import FinalMap, at_end, step_sum
from failsafe_nav.localisation.map_quality import map_quality, summarise_map_quality
from failsafe_nav.localisation.uncertainty import CHI2_2DOF_95, position_nees, position_std
from failsafe_nav.sim.kinematics import wrap_angle


def localisation_records(rollout: TensorDictBase, tolerance: float) -> dict[str, torch.Tensor]:
    """Per episode (B,), over its own steps: position_error_mean / _rmse / _max (m, estimate against
    truth), heading_error_rmse (rad), position_nees_mean / _median and nees_within_95_fraction (NaN
    where the localiser reports no uncertainty), spread_at_goal (m: the belief's smallest
    largest-position-std on the steps the robot was truly within ``tolerance`` m of the goal; NaN if
    it never was: what a confidence stop had to work with) and final_spread (m, when the episode
    ended); and ``position_nees`` (B, T), every step's NEES (NaN after the episode ended)."""
    steps = rollout["steps"]
    active, live, shape = steps["active"], steps["active"].float(), steps["active"].shape
    estimate, pose, rows = steps["pose_estimate"], steps["pose"], steps.reshape(-1)
    error = torch.linalg.vector_norm(estimate[..., :2] - pose[..., :2], dim=-1)
    length = step_sum(live).clamp_min(1)
    nees = position_nees(rows["pose_estimate"], rows["pose"], rows["pose_covariance"]).reshape(shape)
    nees = torch.where(active, nees, torch.nan)
    spread = position_std(rows["pose_covariance"])[:, 0].reshape(shape)
    at_goal = torch.where((goal_gap(steps) < tolerance) & active, spread, torch.inf).amin(1)
    heading = wrap_angle(estimate[..., 2] - pose[..., 2])
    return {
        "position_error_mean": step_sum(live * error) / length,
        "position_error_rmse": (step_sum(live * error.square()) / length).sqrt(),
        "position_error_max": torch.where(active, error, 0.0).amax(1),
        "heading_error_rmse": (step_sum(live * heading.square()) / length).sqrt(),
        **nees_per_episode(nees),
        "spread_at_goal": torch.where(torch.isinf(at_goal), torch.nan, at_goal),
        "final_spread": at_end(spread, steps["done"].squeeze(-1) & active, torch.nan),
        "position_nees": nees,
    }


def nees_per_episode(nees: torch.Tensor) -> dict[str, torch.Tensor]:
    """Mean, median and share <= 5.991 of each episode's NEES (B, T; NaN: undefined, ignored)."""
    defined = ~torch.isnan(nees)
    counted = defined.sum(1)
    undefined = torch.full(nees.shape[:1], torch.nan, device=nees.device)
    some, per_step = counted > 0, counted.clamp_min(1)
    return {
        "position_nees_mean": torch.where(some, torch.where(defined, nees, 0.0).sum(1) / per_step, undefined),
        "position_nees_median": torch.where(some, nees.nanmedian(1).values, undefined),
        "nees_within_95_fraction": torch.where(some, (defined & (nees <= CHI2_2DOF_95)).sum(1) / per_step, undefined),
    }


def map_records(rollout: TensorDictBase, env: TransformedEnv, final_map: FinalMap) -> dict[str, torch.Tensor]:
    """The localiser's own map when each episode ended against the true landmarks
    (:func:`~failsafe_nav.localisation.map_quality.map_quality`)."""
    steps = rollout["steps"]
    observed = (steps["landmark_visible"].long() * steps["active"].long()[..., None]).sum(1)
    sim = env.base_env
    return map_quality(final_map.means, final_map.used, sim.landmarks, sim.landmark_mask, observed)


def nees_statistics(nees: torch.Tensor) -> dict[str, float | None]:
    """Mean, median and share <= 5.991 of NEES values (any shape, NaN = undefined, ignored);
    None for each where no value is defined."""
    defined = nees[~torch.isnan(nees)]
    if defined.numel() == 0:
        return {"position_nees_mean": None, "position_nees_median": None, "nees_within_95_fraction": None}
    return {
        "position_nees_mean": float(defined.double().mean()),
        "position_nees_median": float(defined.median()),
        "nees_within_95_fraction": float((defined <= CHI2_2DOF_95).double().mean()),
    }


def summarise_localisation(records: dict[str, torch.Tensor]) -> dict:
    """Error figures weighted by steps, NEES over every step of every episode (mean, median, share
    inside the 95% bound), the median spread at the goal and, where the localiser keeps one, its map."""
    steps = records["length"]
    total = steps.sum().clamp_min(1)

    def step_weighted_rms(key: str) -> float:
        return float(((records[key].square() * steps).sum() / total).sqrt())

    reached = ~torch.isnan(records["spread_at_goal"])
    return {
        "position_error_mean": float(records["position_error_mean"].mean()),
        "position_error_rmse": step_weighted_rms("position_error_rmse"),
        "position_error_max": float(records["position_error_max"].max()),
        "heading_error_rmse": step_weighted_rms("heading_error_rmse"),
        **nees_statistics(records["position_nees"]),
        # how wide the belief was where the robot truly was at the goal (median over those episodes, m)
        "spread_at_goal_median": float(records["spread_at_goal"][reached].median()) if reached.any() else None,
        **(summarise_map_quality(records) if "map_slots" in records else {}),
    }
