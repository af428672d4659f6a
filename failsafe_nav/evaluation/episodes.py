"""Running seeded evaluation episodes and summarising how they ended."""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from failsafe_nav.localisation.base import CHI2_2DOF_95, Localiser, position_nees, position_std, raise_if_nonfinite
from failsafe_nav.localisation.map_quality import map_quality, summarise_map_quality
from failsafe_nav.pipeline import seed_env
from failsafe_nav.sim.kinematics import wrap_angle
from failsafe_nav.transforms.reward import TERMINATION_CAUSES, FailsafeReward
from failsafe_nav.transforms.stop_rule import StopRule

# no_path: an oracle planner found no free route from start to goal (the episode still runs, as the
# planner drives on, but is counted apart)
OUTCOMES = ("success", "collision", "lost", "false_goal", "timeout", "no_path")


def outcome_names(outcomes) -> list[str]:
    """The OUTCOMES name of each index in ``outcomes`` (an episode record's ``outcome``)."""
    return [OUTCOMES[int(i)] for i in outcomes]


OUTCOME_RATES = tuple(f"{outcome}_rate" for outcome in OUTCOMES)  # the summary keys of their shares


def format_rates(summary: dict) -> str:
    """The share of each outcome in words: ``success 80.0%  collision 5.0%  ...``."""
    return "  ".join(f"{outcome} {summary[f'{outcome}_rate']:.1%}" for outcome in OUTCOMES)


def format_nees(summary: dict) -> str:
    """The summary's position error and NEES figures in words, or why there are none."""
    if summary.get("position_nees_mean") is None:
        if summary.get("position_error_rmse", 0.0) == 0.0:
            return "pose exact (the localiser is the ground truth)"
        return f"position RMSE {summary['position_error_rmse']:.3f} m, NEES n/a (the localiser reports no uncertainty)"
    return (
        f"position RMSE {summary['position_error_rmse']:.3f} m, "
        f"position NEES mean {summary['position_nees_mean']:.2f} median {summary['position_nees_median']:.2f}, "
        f"{summary['nees_within_95_fraction']:.1%} of steps <= 5.99 (honest: 95%)"
    )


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


# the outcome of an episode that did not truly reach the goal, by its termination cause
OUTCOME_OF_CAUSE = {
    "running": "timeout",
    "goal_believed": "false_goal",
    "collision": "collision",
    "lost": "lost",
    "truncated": "timeout",
}


# OUTCOMES index of each TERMINATION_CAUSES index, built once (classify runs every evaluation step)
OUTCOME_INDEX_OF_CAUSE = torch.tensor([OUTCOMES.index(OUTCOME_OF_CAUSE[cause]) for cause in TERMINATION_CAUSES])


def outcome_of(success: torch.Tensor, termination: torch.Tensor) -> torch.Tensor:
    """Outcome index into :data:`OUTCOMES` (same shape) of episodes that ended truly at the goal
    (``success``, bool) or else for the reason ``termination`` (index into TERMINATION_CAUSES)."""
    table = OUTCOME_INDEX_OF_CAUSE.to(termination.device)
    return torch.where(success, OUTCOMES.index("success"), table[termination])


def classify(final: TensorDictBase) -> torch.Tensor:
    """Outcome index into :data:`OUTCOMES` (B,) of each episode's last step, from ``success`` and
    the reward's ``termination`` cause.

    success: declared arrival and was truly within the goal tolerance (the reward's ``success``).
    collision: hit a landmark or left the bounds. lost: ended by the reward's lost case.
    false_goal: declared arrival, truly was not there. timeout: ran out of steps without declaring
    (inside the radius or not: ``inside_at_timeout_rate`` counts the former).
    """
    return outcome_of(final["success"].squeeze(-1), final["termination"].squeeze(-1))


def reward_of(env: TransformedEnv) -> FailsafeReward | None:
    """The env chain's reward transform, None where it has none."""
    return next((t for t in env.transform if isinstance(t, FailsafeReward)), None)


def episode_steps(env: TransformedEnv, policy, seed: int, max_steps: int):
    """One seeded greedy episode per env row: yields ``(td, now, active)`` each step, ``td`` the
    step's input and action, ``now`` its ``next`` entry, ``active`` (B,) bool the rows whose episode
    had not ended before this step; stops when every row's episode has ended or at ``max_steps``.
    The loop every evaluation shares (:func:`run_episodes`, the stop-rule scoring)."""
    seed_env(env, seed)
    td = env.reset()
    if hasattr(policy, "bind"):  # a privileged (oracle) policy reads the true map of this env
        policy.bind(env)
    finished = torch.zeros(env.batch_size[0], dtype=torch.bool, device=td.device)
    yield td, None, None  # the reset state, before the first step
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(max_steps):
            td = env.step(policy(td))
            raise_if_nonfinite(env)  # evaluation reads every step anyway
            now = td["next"]
            yield td, now, ~finished
            finished = finished | now["done"].squeeze(-1)
            if bool(finished.all()):
                break
            td = step_mdp(td)


def blind_mask(env: TransformedEnv, position: torch.Tensor, min_landmarks: int) -> torch.Tensor:
    """(B,) bool: fewer than ``min_landmarks`` real landmarks within the sensor range of the
    (true) ``position`` (B, 2) m: the robot drives blind there, whatever its sensor returned."""
    sim = env.base_env
    near = torch.linalg.vector_norm(sim.landmarks - position[:, None], dim=-1) <= sim.sensor_range
    return (near & sim.landmark_mask).sum(-1) < min_landmarks


@torch.no_grad()
def run_episodes(env: TransformedEnv, policy, seed: int, max_steps: int, trace=None) -> dict[str, torch.Tensor]:
    """One episode per env row from seed ``seed``; per-episode records (B,) on the CPU.
    ``trace`` (an :class:`~failsafe_nav.recording.trace.EpisodeTrace`) records the first rows
    step by step.

    Records: outcome (index into OUTCOMES), return, length (steps), path_length (m, true),
    straight_distance (m, start to goal), final_goal_distance (m, true, when it ended),
    position_error_mean / _rmse / _max (m, estimate vs truth over the episode's steps),
    heading_error_rmse (rad), position_nees_mean / _median, nees_within_95_fraction (over the
    episode's steps; NaN where the localiser reports no uncertainty), lost_steps,
    blind_length (m driven with fewer than the reward's ``min_landmarks`` real landmarks within
    sensor range of the true pose), declared_probability (the belief's P(true distance <
    goal_tolerance) at the step the robot declared arrival; NaN where it did not declare),
    spread_at_goal (m: the belief's smallest largest-position-std on the steps the robot was truly
    within the reward's goal tolerance; NaN if it never was: what a confidence stop had to work
    with), final_spread (m, the belief's largest position std when the episode ended),
    planned_blind_length (m, an oracle planner's planned route) and planned_spread (m, the
    belief-space planner's predicted largest std at the goal), where the policy plans; and
    ``position_nees`` (B, T), every step's NEES (NaN after the episode ended).
    """
    steps_iter = episode_steps(env, policy, seed, max_steps)
    td, _, _ = next(steps_iter)
    batch = env.batch_size[0]
    device = td.device

    def zeros(dtype=torch.float32):
        return torch.zeros(batch, dtype=dtype, device=device)

    finished, no_path = zeros(torch.bool), zeros(torch.bool)
    outcome, ret, length, final_gap = zeros(torch.long), zeros(), zeros(), zeros()
    error_sum, error_sq, error_max, lost_steps, path, blind = zeros(), zeros(), zeros(), zeros(), zeros(), zeros()
    heading_sq, step_nees = zeros(), []
    declared_probability = torch.full((batch,), torch.nan, device=device)
    final_spread = torch.full((batch,), torch.nan, device=device)
    start, goal = td["pose"][:, :2].clone(), td["goal"].clone()
    reward = reward_of(env)
    stop_rule = reward.stop_rule if reward is not None else StopRule()
    tolerance = stop_rule.goal_tolerance
    min_landmarks = reward.min_landmarks if reward is not None else 2
    spread_at_goal = torch.full((batch,), torch.inf, device=device)
    localiser = next((t for t in env.transform if isinstance(t, Localiser)), None)
    own_map = localiser.estimated_landmarks() if localiser is not None else None
    observed = torch.zeros(td["landmark_visible"].shape, dtype=torch.long, device=device)
    if trace is not None:
        trace.start(env, td)
    for td, now, running in steps_iter:
        if "no_path" in td.keys():
            no_path |= td["no_path"].squeeze(-1) & running
        active = running.float()
        error = torch.linalg.vector_norm(now["pose_estimate"][:, :2] - now["pose"][:, :2], dim=-1)
        error_sum += active * error
        error_sq += active * error.square()
        error_max = torch.where(finished, error_max, torch.maximum(error_max, error))
        heading_sq += active * wrap_angle(now["pose_estimate"][:, 2] - now["pose"][:, 2]).square()
        nees = position_nees(now["pose_estimate"], now["pose"], now["pose_covariance"])
        step_nees.append(torch.where(finished, torch.nan, nees))
        lost_steps += active * now["lost"].squeeze(-1).float()
        step_length = torch.linalg.vector_norm(now["pose"][:, :2] - td["pose"][:, :2], dim=-1)
        path += active * step_length
        # a step is blind where it starts blind: the planner charges a cell's cost to the moves out of it
        blind += active * step_length * blind_mask(env, td["pose"][:, :2], min_landmarks).float()
        length += active
        done = now["done"].squeeze(-1) & running
        outcome = torch.where(done, classify(now), outcome)
        ret = torch.where(done, now["episode_reward"].squeeze(-1), ret)
        gap = torch.linalg.vector_norm(now["goal"] - now["pose"][:, :2], dim=-1)
        final_gap = torch.where(done, gap, final_gap)
        declared = done & (now["termination"].squeeze(-1) == TERMINATION_CAUSES.index("goal_believed"))
        # computed for every row (no host read to skip the steps where nobody declares)
        declared_probability = torch.where(declared, stop_rule.arrival_probability(now), declared_probability)
        spread = position_std(now["pose_covariance"])[:, 0]
        final_spread = torch.where(done, spread, final_spread)
        spread_at_goal = torch.where((gap < tolerance) & running, torch.minimum(spread_at_goal, spread), spread_at_goal)
        observed += now["landmark_visible"].long() * active.long()[:, None]
        if own_map is not None:  # the map as it was when the episode ended
            means, used = localiser.estimated_landmarks()
            keep = finished[:, None]
            own_map = (torch.where(keep[..., None], own_map[0], means), torch.where(keep, own_map[1], used))
        finished |= done
        if trace is not None:
            trace.step(now, running)
    outcome = torch.where(no_path, OUTCOMES.index("no_path"), outcome)
    steps = length.clamp_min(1)
    nees = torch.stack(step_nees, 1) if step_nees else torch.full((batch, 0), torch.nan, device=device)
    defined = ~torch.isnan(nees)
    counted = defined.sum(1)
    nees_zeroed = torch.where(defined, nees, 0.0)
    undefined = torch.full_like(ret, torch.nan)
    records = {
        "outcome": outcome,
        "return": ret,
        "length": length,
        "path_length": path,
        "straight_distance": torch.linalg.vector_norm(goal - start, dim=-1),
        "final_goal_distance": final_gap,
        "position_error_mean": error_sum / steps,
        "position_error_rmse": (error_sq / steps).sqrt(),
        "position_error_max": error_max,
        "heading_error_rmse": (heading_sq / steps).sqrt(),
        "position_nees_mean": torch.where(counted > 0, nees_zeroed.sum(1) / counted.clamp_min(1), undefined),
        "position_nees_median": torch.where(
            counted > 0, nees.nanmedian(1).values if nees.shape[1] else undefined, undefined
        ),
        "nees_within_95_fraction": torch.where(
            counted > 0, (defined & (nees <= CHI2_2DOF_95)).sum(1) / counted.clamp_min(1), undefined
        ),
        "lost_steps": lost_steps,
        "blind_length": blind,
        "declared_probability": declared_probability,
        "spread_at_goal": torch.where(torch.isinf(spread_at_goal), torch.nan, spread_at_goal),
        "position_nees": nees,
    }
    records["final_spread"] = final_spread
    for name in ("planned_blind_length", "planned_spread"):  # what an oracle planner planned, where it plans
        planned = getattr(policy, name, None)
        if planned is not None:
            records[name] = planned.clone()
    if own_map is not None:
        sim = env.base_env
        records.update(map_quality(*own_map, sim.landmarks, sim.landmark_mask, observed))
    return {key: value.cpu() for key, value in records.items()}


def _nanmean(values: torch.Tensor | None) -> float | None:
    if values is None or bool(torch.isnan(values).all()):
        return None
    return float(values[~torch.isnan(values)].double().mean())


def _planned_against_realised(records: dict[str, torch.Tensor]) -> dict[str, float | None]:
    declared = ~torch.isnan(records["declared_probability"]) & ~torch.isnan(records["planned_spread"])
    if not bool(declared.any()):
        return {"planned_spread_median": None, "declared_spread_median": None}
    return {
        "planned_spread_median": float(records["planned_spread"][declared].median()),
        "declared_spread_median": float(records["final_spread"][declared].median()),
    }


def summarise(records: dict[str, torch.Tensor], tolerance: float = 0.5) -> dict[str, float]:
    """Rates of each outcome (with a 95% Wilson interval), localisation error, SPL and return;
    ``tolerance`` (m) is the reward's goal tolerance (for ``inside_at_timeout_rate``).

    SPL uses the straight start-goal distance as the shortest path (a lower bound where
    obstacles are in the way, so SPL here is an upper bound on the true SPL).
    """
    n = len(records["outcome"])
    summary: dict[str, float] = {"episodes": n}
    for index, name in enumerate(OUTCOMES):
        rate = float((records["outcome"] == index).double().mean())  # a count over n: no float32 noise in metrics.json
        summary[f"{name}_rate"] = rate
        summary[f"{name}_rate_ci95"] = list(wilson_interval(rate, n))
    success = (records["outcome"] == OUTCOMES.index("success")).float()
    shortest = records["straight_distance"]
    spl = success * shortest / torch.maximum(records["path_length"], shortest).clamp_min(1e-6)
    total_steps = records["length"].sum().clamp_min(1)
    false_goal = records["outcome"] == OUTCOMES.index("false_goal")
    summary.update(
        {
            "mean_return": float(records["return"].mean()),
            "mean_length": float(records["length"].mean()),
            "path_length": float(records["path_length"].mean()),
            "spl": float(spl.mean()),
            "position_error_mean": float(records["position_error_mean"].mean()),
            "position_error_rmse": float(
                ((records["position_error_rmse"].square() * records["length"]).sum() / total_steps).sqrt()
            ),
            "position_error_max": float(records["position_error_max"].max()),
            "heading_error_rmse": float(
                ((records["heading_error_rmse"].square() * records["length"]).sum() / total_steps).sqrt()
            ),
            # over every step of every episode: NEES mean and median, share inside the 95% bound
            **nees_statistics(records["position_nees"]),
            "lost_step_fraction": float(records["lost_steps"].sum() / total_steps),
            # what bounds a confidence stop: how often the robot was truly at the goal, and how wide
            # its belief was there (median over those episodes, m)
            **(spread_statistics(records["spread_at_goal"]) if "spread_at_goal" in records else {}),
            # the localiser's own map when each episode ended, where it keeps one
            **(summarise_map_quality(records) if "map_slots" in records else {}),
            # timeouts that ended truly inside the goal radius: arrivals the robot never declared
            "inside_at_timeout_rate": float(
                ((records["outcome"] == OUTCOMES.index("timeout")) & (records["final_goal_distance"] < tolerance))
                .double()
                .mean()
            ),
            # metres driven blind (fewer than min_landmarks landmarks in sensor range of the true pose)
            **({"blind_length_mean": float(records["blind_length"].mean())} if "blind_length" in records else {}),
            **(
                {"planned_blind_length_mean": float(records["planned_blind_length"].mean())}
                if "planned_blind_length" in records
                else {}
            ),
            # predicted (belief-space planner) against realised spread at the goal, median over declarations
            **(
                _planned_against_realised(records)
                if "planned_spread" in records and "declared_probability" in records
                else {}
            ),
            # the belief's own arrival probability where it declared (mean over declarations)
            "declared_probability_mean": _nanmean(records.get("declared_probability")),
            # how far from the goal the robot truly was when it believed it had arrived (m)
            "false_goal_distance_mean": float(records["final_goal_distance"][false_goal].mean())
            if false_goal.any()
            else 0.0,
        }
    )
    return summary


def spread_statistics(spread_at_goal: torch.Tensor) -> dict[str, float | None]:
    """The median belief spread (m) on the steps episodes were truly at the goal (None: never)."""
    reached = ~torch.isnan(spread_at_goal)
    return {"spread_at_goal_median": float(spread_at_goal[reached].median()) if reached.any() else None}


def wilson_interval(rate: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a binomial rate from ``n`` trials."""
    if n == 0:
        return (0.0, 1.0)
    centre = (rate + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(rate * (1 - rate) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def evaluate_policy(
    env: TransformedEnv, policy, seed: int, max_steps: int, trace=None
) -> tuple[dict[str, float], dict[str, torch.Tensor]]:
    """Summary and per-episode records of one seeded batch of episodes."""
    records = run_episodes(env, policy, seed, max_steps, trace)
    reward = reward_of(env)
    return summarise(records, reward.goal_tolerance if reward is not None else 0.5), records
