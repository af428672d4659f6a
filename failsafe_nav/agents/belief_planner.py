"""A belief-space planner (ORACLE): the route whose predicted belief at the goal is tightest.

The Belief Roadmap idea (Prentice & Roy, 2009) on the coastal planner's grid: candidate routes
(coastal plans at several blind costs, each also forced to either side of the straight line by a
barrier from the start-goal midpoint) are scored by the position covariance an EKF-SLAM would have
along them on the true map: the filter's own motion and measurement models, fed the odometry of the
route and the noise-free measurements of the landmarks in sensor range along it (the covariance
recursion does not depend on the noise draws, only on where the robot is and what it sees). The
robot then follows the route with the highest predicted P(true distance < goal_tolerance) at the
goal, exactly as the coastal planner follows its one route. Under the particle filters the EKF
prediction is an approximation of their spread.

PRIVILEGED like the coastal planner: it reads the true map and start pose to plan, never the true
pose while driving. ``planned_spread`` (B,) m and ``predicted_arrival_probability`` (B,) record the
prediction for each env's episode (evaluation compares them with the realised spread).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated

import numpy as np
import torch
from tensordict import TensorDict

from failsafe_nav.agents.planner import CoastalPlanner, descend, grid_centres
from failsafe_nav.arguments import ConfigError, checked, non_empty
from failsafe_nav.localisation.base import Localiser
from failsafe_nav.localisation.uncertainty import position_std
from failsafe_nav.sim.kinematics import wrap_angle
from failsafe_nav.sim.sensor import true_range_bearing
from failsafe_nav.transforms.arrival import arrival_probability

BARRIER_HALF_WIDTH = 0.5  # m: half the width of the wall that forces a route to one side


def route_poses(points: np.ndarray, start_heading: float, spacing: float) -> np.ndarray:
    """Poses (T, 3) (x m, y m, heading rad) every ``spacing`` m along the polyline ``points`` (N, 2),
    heading along the route and ``start_heading`` at the first pose."""
    steps = np.linalg.norm(np.diff(points, axis=0), axis=-1)
    keep = np.concatenate([[True], steps > 1e-9])
    points, steps = points[keep], steps[steps > 1e-9]
    if len(points) < 2:
        return np.array([[*points[0], start_heading]])
    along = np.concatenate([[0.0], np.cumsum(steps)])
    s = np.append(np.arange(0.0, along[-1], spacing), along[-1])
    xy = np.stack([np.interp(s, along, points[:, 0]), np.interp(s, along, points[:, 1])], -1)
    delta = np.diff(xy, axis=0)
    heading = np.concatenate([[start_heading], np.arctan2(delta[:, 1], delta[:, 0])])
    return np.concatenate([xy, heading[:, None]], -1)


class BeliefSpacePlanner(CoastalPlanner):
    """Coastal plans at each of ``candidate_blind_costs`` (and, with ``both_sides``, each forced to
    either side of the straight line), the one followed whose EKF-predicted belief at the goal gives
    the highest arrival probability within ``goal_tolerance`` m; routes longer than
    ``max_route_steps`` steps are dropped while a shorter one exists (they would time out).

    Args:
        predictor: the EKF-SLAM that predicts the covariance (``/localiser@predictor: ekf_slam`` in
            the option's defaults: the run's noise, the run's filter settings).
        goal_tolerance: m, the reward's. max_route_steps: the env's step limit.
        candidate_blind_costs: blind costs of the candidate plans (at least one).
        both_sides: also plan each forced left and right of the start-goal line.
        Other arguments: :class:`CoastalPlanner`'s (``blind_cost`` is unused: the chosen
        candidate's cost is followed).
    """

    @checked
    def __init__(
        self,
        predictor: Localiser,
        goal_tolerance: float = 0.5,
        candidate_blind_costs: Annotated[Sequence[float], non_empty()] = (0.0, 1.0, 3.0, 10.0),
        both_sides: bool = True,
        max_route_steps: int = 200,
        name: str = "belief_planner",
        **kwargs,
    ):
        if not isinstance(predictor, Localiser) or not hasattr(predictor, "step"):
            raise ConfigError(
                f"agent.predictor must be an EKF-SLAM localiser's config (with _target_), "
                f"got {type(predictor).__name__}"
            )
        super().__init__(name=name, **kwargs)
        self.predictor = predictor
        self.goal_tolerance, self.max_route_steps = float(goal_tolerance), int(max_route_steps)
        self.candidate_blind_costs = [float(c) for c in candidate_blind_costs]
        self.both_sides = bool(both_sides)

    def bind(self, env) -> None:
        super().bind(env)
        b, device = self.base.num_envs, self.base.device
        self.planned_spread = torch.full((b,), float("nan"), device=device)
        self.predicted_arrival_probability = torch.full((b,), float("nan"), device=device)

    def barriers(self, row: int) -> list[np.ndarray | None]:
        """No barrier, and with ``both_sides`` a wall on each side of the start-goal line: from a cell
        beyond the midpoint out to the bounds, ``BARRIER_HALF_WIDTH`` m either side of the normal."""
        if not self.both_sides:
            return [None]
        base = self.base
        cells = grid_centres(base.bounds[row].cpu().numpy(), self.resolution)  # (H, W, 2)
        start, goal = base.pose[row, :2].cpu().numpy(), base.goal[row].cpu().numpy()
        line = goal - start
        length = float(np.linalg.norm(line))
        if length < 4 * self.resolution:
            return [None]
        along = line / length
        normal = np.array([-along[1], along[0]])  # left of the start-goal direction
        offset = cells - 0.5 * (start + goal)
        across, out = offset @ along, offset @ normal
        wall = np.abs(across) < BARRIER_HALF_WIDTH
        return [None, wall & (out > self.resolution), wall & (out < -self.resolution)]

    def plan(self, rows: torch.Tensor) -> None:
        """For each row: every candidate route, its predicted belief at the goal, the best followed."""
        base = self.base
        spacing = float(self.action_table[:, 0].abs().max()) * self.dt  # m per step at full speed
        candidates = []  # (row index in rows, blind cost, (field, blind), poses)
        for index, row in enumerate(rows.tolist()):  # once per episode and env: not a hot path
            seen = set()
            origin = base.bounds[row, :2].cpu().numpy()
            start_pose = base.pose[row].cpu().numpy()
            goal = base.goal[row].cpu().numpy()
            for blind_cost in self.candidate_blind_costs:
                for barrier in self.barriers(row):
                    plan = self.field_for(row, blind_cost, barrier)
                    route = descend(plan[0], self.start_cell(row))
                    if not route or tuple(route) in seen:
                        continue
                    seen.add(tuple(route))
                    centres = origin + (np.array(route)[:, ::-1] + 0.5) * self.resolution
                    points = np.concatenate([start_pose[None, :2], centres, goal[None]])
                    candidates.append((index, blind_cost, plan, route_poses(points, float(start_pose[2]), spacing)))
        if not candidates:  # no free route anywhere: the coastal planner's fields (and its no_path)
            return super().plan(rows)
        probability, spread = self.predict(rows, candidates)
        plans, costs = [None] * len(rows), [self.blind_cost] * len(rows)
        best = torch.full((len(rows),), -1.0)
        for k, (index, blind_cost, plan, poses) in enumerate(candidates):
            score = float(probability[k])
            if len(poses) > self.max_route_steps:  # would time out: only if nothing else exists
                score -= 2.0
            if score > best[index]:
                best[index], plans[index], costs[index] = score, plan, blind_cost
                self.planned_spread[rows[index]] = spread[k]
                self.predicted_arrival_probability[rows[index]] = probability[k]
        for index, row in enumerate(rows.tolist()):
            if plans[index] is None:  # this row has no route: plan as the coastal planner does
                plans[index] = self.field_for(row, self.blind_cost)
        self.install(rows, plans, costs)

    @torch.no_grad()
    def predict(self, rows: torch.Tensor, candidates: list) -> tuple[torch.Tensor, torch.Tensor]:
        """The EKF-SLAM covariance at the end of each candidate's poses, batched over candidates:
        (arrival probability at the goal (K,), its largest position std (K,) m). The belief is taken
        centred on the goal (the robot stops where it believes the goal is)."""
        base = self.base
        device = base.landmarks.device
        env_rows = rows[torch.tensor([c[0] for c in candidates])]
        lengths = torch.tensor([len(c[3]) for c in candidates], device=device)
        horizon = int(lengths.max())
        poses = torch.stack(
            [
                torch.from_numpy(np.concatenate([c[3], np.repeat(c[3][-1:], horizon - len(c[3]), 0)])).float()
                for c in candidates
            ]
        ).to(device)  # (K, T, 3)
        landmarks, mask = base.landmarks[env_rows], base.landmark_mask[env_rows]
        k = len(candidates)
        predictor = self.predictor.to(device)
        predictor.start(
            torch.arange(k, device=device),
            poses[:, 0],
            TensorDict({"landmark_range": torch.zeros(k, landmarks.shape[1], device=device)}, [k]),
        )
        key = predictor.covariance_key
        final = predictor.outputs(TensorDict({}, [k]))[key].clone()
        sensor_range = self.visibility_range
        for t in range(1, horizon):
            moved = poses[:, t, :2] - poses[:, t - 1, :2]
            odometry = torch.stack(
                [
                    torch.linalg.vector_norm(moved, dim=-1) / self.dt,
                    wrap_angle(poses[:, t, 2] - poses[:, t - 1, 2]) / self.dt,
                ],
                -1,
            )
            ranges, bearing = true_range_bearing(poses[:, t], landmarks)
            visible = mask & (ranges <= sensor_range)
            zero = torch.zeros_like(ranges)
            predictor.step(odometry, torch.where(visible, ranges, zero), torch.where(visible, bearing, zero), visible)
            now = predictor.outputs(TensorDict({}, [k]))[key]
            final = torch.where((lengths - 1 == t)[:, None, None], now, final)
        centred = torch.zeros(k, 2, device=device)
        return arrival_probability(centred, final, self.goal_tolerance).cpu(), position_std(final)[:, 0].cpu()
