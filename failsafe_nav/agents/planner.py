"""Oracle planners: what a roboticist with the true map would use instead of a learned policy.

PRIVILEGED: besides the simulator, the ground-truth localiser and the metrics, these are the only
components allowed to read the truth (the map's landmarks and bounds, never the true pose). They
plan on the true map once per episode and follow the plan from the *believed* pose
(``pose_estimate``), so they drive under the same localiser and stop under the same reward rule as
any learned arm. ``agent=coastal_planner`` minimises path length plus a cost for cells that see
fewer than ``min_landmarks`` landmarks ("coastal navigation", Roy, Burgard, Fox & Thrun 1999);
``agent=shortest_planner`` is the same with that cost at zero.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated

import numpy as np
import torch
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from tensordict import TensorDictBase

from failsafe_nav.arguments import at_least, checked, non_negative, positive
from failsafe_nav.capabilities import Capabilities
from failsafe_nav.localisation.uncertainty import position_std
from failsafe_nav.sim.kinematics import unicycle_step

NEIGHBOURS = ((0, 1), (1, 0), (1, 1), (1, -1))  # half of the 8-neighbourhood: edges are undirected
APPROACH_RADIUS = 1.0  # m from the goal within which rollouts are scored by their straight distance to it


class PlanningPolicy:
    """A policy that needs no training and binds to the env it drives: ``bind(env)`` before the
    first step (:func:`~failsafe_nav.evaluation.rollout.rollout` does it). Evaluable without a
    checkpoint and usable as a reference (``eval.references``)."""

    capabilities = Capabilities(trains=False)  # an oracle (PrivilegedPolicy) is privileged too

    def bind(self, env) -> None:
        raise NotImplementedError


class PrivilegedPolicy(PlanningPolicy):
    """A planning policy that reads the true map of the env it drives (an oracle; a teacher must be one)."""

    capabilities = Capabilities(trains=False, privileged=True)


def grid_centres(bounds, resolution: float) -> np.ndarray:
    """(H, W, 2) m: the centres of the ``resolution`` m cells covering ``bounds`` (xmin, ymin, xmax,
    ymax), row i at y, column j at x: the planners' grid."""
    xmin, ymin, xmax, ymax = (float(b) for b in bounds)
    width, height = int(np.ceil((xmax - xmin) / resolution)), int(np.ceil((ymax - ymin) / resolution))
    xs = xmin + (np.arange(width) + 0.5) * resolution
    ys = ymin + (np.arange(height) + 0.5) * resolution
    return np.stack(np.meshgrid(xs, ys), -1)


def landmark_cover(
    grid: np.ndarray,
    origin: np.ndarray,
    resolution: float,
    landmarks: np.ndarray,
    visibility_range: float,
    clearance: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Per cell of ``grid`` (H, W, 2) (:func:`grid_centres` of ``resolution`` m cells from ``origin``
    (xmin, ymin)): how many ``landmarks`` (L, 2) lie within ``visibility_range`` m of its centre (int),
    and whether one lies closer than ``clearance`` m (bool). Each landmark touches only the block of
    cells it can reach (L small blocks, not an (H W, L) distance matrix: 3x faster on 40 landmarks)."""
    height, width = grid.shape[:2]
    seen, near = np.zeros((height, width), dtype=np.int64), np.zeros((height, width), dtype=bool)
    reach = max(visibility_range, clearance)
    for landmark in landmarks:  # once per plan, not per step
        low = np.floor((landmark - reach - origin) / resolution).astype(int) - 1
        high = np.ceil((landmark + reach - origin) / resolution).astype(int) + 2
        (j0, i0), j1, i1 = np.maximum(low, 0), min(high[0], width), min(high[1], height)
        if j0 >= j1 or i0 >= i1:
            continue
        distance = np.linalg.norm(grid[i0:i1, j0:j1] - landmark, axis=-1)
        seen[i0:i1, j0:j1] += distance <= visibility_range
        near[i0:i1, j0:j1] |= distance < clearance
    return seen, near


def cost_to_go(
    landmarks: np.ndarray,
    bounds: np.ndarray,
    goal: np.ndarray,
    resolution: float,
    clearance: float,
    visibility_range: float,
    min_landmarks: int,
    blind_cost: float,
    with_blind: bool = False,
    blocked: np.ndarray | None = None,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Cost-to-go (H, W) to ``goal`` (2,) over a grid of ``resolution`` m cells covering ``bounds``
    (xmin, ymin, xmax, ymax); ``landmarks`` (L, 2) real landmarks only. A cell closer than
    ``clearance`` m to a landmark, or within ``clearance`` of the bounds, is blocked (inf). A
    cell costs 1 per m, plus ``blind_cost`` per m where it sees fewer than ``min_landmarks``
    landmarks within ``visibility_range`` m. Dijkstra from the goal over the 8-connected grid.
    ``with_blind``: also return the blind cells (H, W) bool. ``blocked`` (H, W) bool: more cells to
    block (the belief-space planner's barriers that force a route to one side)."""
    xmin, ymin, xmax, ymax = (float(b) for b in bounds)
    grid = grid_centres(bounds, resolution)
    height, width = grid.shape[:2]
    cells = grid.reshape(-1, 2)  # row-major: index = i * width + j
    seen, near = landmark_cover(grid, np.array([xmin, ymin]), resolution, landmarks, visibility_range, clearance)
    seen, near = seen.reshape(-1), near.reshape(-1)
    inside = (cells[:, 0] > xmin + clearance) & (cells[:, 0] < xmax - clearance)
    inside &= (cells[:, 1] > ymin + clearance) & (cells[:, 1] < ymax - clearance)
    free = ~near & inside
    if blocked is not None:
        free &= ~blocked.reshape(-1)
    cost = 1.0 + blind_cost * (seen < min_landmarks)
    index = np.arange(height * width).reshape(height, width)
    rows, cols, weights = [], [], []
    for di, dj in NEIGHBOURS:
        a = index[max(0, -di) : height - max(0, di), max(0, -dj) : width - max(0, dj)].ravel()
        b = a + di * width + dj
        keep = free[a] & free[b]
        a, b = a[keep], b[keep]
        rows.append(a)
        cols.append(b)
        weights.append(resolution * np.hypot(di, dj) * 0.5 * (cost[a] + cost[b]))
    graph = coo_matrix(
        (np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(len(cells), len(cells))
    ).tocsr()
    blind = (seen < min_landmarks).reshape(height, width)
    free_cells = np.flatnonzero(free)
    if len(free_cells) == 0:
        out = np.full((height, width), np.inf)
        return (out, blind) if with_blind else out
    goal_cell = free_cells[np.argmin(np.linalg.norm(cells[free_cells] - goal, axis=-1))]
    out = dijkstra(graph, directed=False, indices=int(goal_cell))
    out[~free] = np.inf
    out = out.reshape(height, width)
    return (out, blind) if with_blind else out


def descend(field: np.ndarray, start: tuple[int, int]) -> list[tuple[int, int]]:
    """The planned route: the cells (row, column) of the steepest descent of the cost-to-go
    ``field`` (H, W) over the 8-neighbourhood from ``start`` to the goal (its zero); [] where the
    start has no finite cost (no route)."""
    height, width = field.shape
    i, j = start
    if not (0 <= i < height and 0 <= j < width) or not np.isfinite(field[i, j]):
        return []
    route = [(i, j)]
    for _ in range(height * width):  # a descent visits each cell at most once
        if field[i, j] == 0.0:
            break
        window = field[max(i - 1, 0) : i + 2, max(j - 1, 0) : j + 2]
        di, dj = np.unravel_index(np.argmin(window), window.shape)
        a, b = max(i - 1, 0) + di, max(j - 1, 0) + dj
        if field[a, b] >= field[i, j]:  # a local minimum off the goal cannot happen on a Dijkstra field
            break
        i, j = a, b
        route.append((i, j))
    return route


def planned_blind_length(field: np.ndarray, blind: np.ndarray, start: tuple[int, int], resolution: float) -> float:
    """Metres of the planned route (:func:`descend` from ``start``) that are blind, each move counted
    blind by the share of its two end cells that are (``blind`` (H, W) bool), as the field's own
    edge costs are. NaN where there is no route."""
    route = descend(field, start)
    if not route:
        return float("nan")
    cells = np.array(route)
    steps = resolution * np.hypot(*np.diff(cells, axis=0).T)
    seen = blind[cells[:, 0], cells[:, 1]].astype(float)
    return float((steps * 0.5 * (seen[:-1] + seen[1:])).sum())


class GridPlanner(PlanningPolicy):
    """Grid planner on a map of landmarks (:meth:`known_map`, which a subclass gives), followed from
    the believed pose.

    Each step it tries every first action followed by every held action for
    ``lookahead_steps - 1`` steps (5 x 5 rollouts of the unicycle from ``pose_estimate``), drops
    rollouts that enter a blocked cell, and takes the first action of the one with the lowest
    cost: the cost of the cells it drives through up to a point of it plus the cost-to-go from
    there, at its best point (a receding horizon on the plan's own costs, so open water crossed on
    the way is charged and the robot keeps to the planned route; within 1 m of the goal the
    cost-to-go is the straight distance to it, so that it drives through the believed goal, where a
    wide belief's stop can fire, rather than beside it). ``planned_blind_length`` (B,) m: the blind
    metres of each env's planned route (the descent of its cost-to-go from the start).
    Writes ``action`` and ``no_path`` (B, 1): no free route joins start and goal (the episode is
    then counted as its own outcome, ``no_path``).

    Args:
        linear_velocities, angular_velocities: the env's action table (m/s, rad/s).
        dt: s per step. resolution: m per grid cell. clearance: m kept from landmark centres.
        visibility_range: m within which a landmark counts as seen. min_landmarks: fewer is blind.
        blind_cost: extra cost per m of blind cells (0: the shortest path).
        lookahead_steps: steps each rollout looks ahead.
        belief_margin: while following, a rollout point closer than ``clearance + belief_margin *
            sigma`` to a landmark is blocked, sigma the belief's largest position std (m): the
            obstacles grown by how far off the robot may be; never grown over the goal (the margin is
            capped at the goal's own clearance), and dropped when it blocks every rollout.
        smooth_field: score rollouts on the cost-to-go read bilinearly between cell centres
            (:meth:`interpolated_cost_to_go`); false reads it per cell (the follower before
            2026-12-21, which the teachers keep).
    """

    @checked
    def __init__(
        self,
        linear_velocities: Sequence[float] = (1.0,),
        angular_velocities: Sequence[float] = (-2.0, -1.0, 0.0, 1.0, 2.0),
        dt: float = 0.25,
        resolution: Annotated[float, positive()] = 0.25,
        clearance: Annotated[float, non_negative()] = 1.4,
        visibility_range: float = 5.0,
        min_landmarks: int = 2,
        blind_cost: Annotated[float, non_negative()] = 1.0,
        lookahead_steps: Annotated[int, at_least(1)] = 4,
        belief_margin: Annotated[float, non_negative()] = 2.0,
        smooth_field: bool = True,
        name: str = "coastal_planner",
    ):
        v = torch.tensor(list(linear_velocities), dtype=torch.float32)
        w = torch.tensor(list(angular_velocities), dtype=torch.float32)
        self.action_table = torch.cartesian_prod(v, w)  # (A, 2), the env's index order
        self.dt, self.resolution, self.clearance = float(dt), float(resolution), float(clearance)
        self.visibility_range, self.min_landmarks = float(visibility_range), int(min_landmarks)
        self.blind_cost, self.lookahead_steps, self.name = float(blind_cost), int(lookahead_steps), name
        self.belief_margin = float(belief_margin)
        self.smooth_field = bool(smooth_field)
        # (column, row) offsets of the four cell centres around a point, for the bilinear read
        self.corner_offsets = torch.tensor([[0, 1, 0, 1], [0, 0, 1, 1]])
        self.base = None

    def bind(self, env) -> None:
        self.base = env.base_env
        b, device = self.base.num_envs, self.base.device
        self.action_table = self.action_table.to(device)
        self.corner_offsets = self.corner_offsets.to(device)
        self.field = torch.full((b, 1, 1), float("inf"), device=device)  # cost-to-go, padded to the largest grid
        self.origin = torch.zeros(b, 2, device=device)
        self.cell_cost = torch.full((b, 1, 1), float("inf"), device=device)  # per m driven through a cell
        self.planned_goal = torch.full((b, 2), float("nan"), device=device)
        self.goal = torch.full((b, 2), float("nan"), device=device)  # this step's goal (known_goal)
        self.no_path = torch.zeros(b, dtype=torch.bool, device=device)
        self.planned_blind_length = torch.full((b,), float("nan"), device=device)
        self.margin_cap = torch.zeros(b, 1, device=device)  # m: the belief margin that keeps the goal free

    def plan(self, rows: torch.Tensor) -> None:
        """Cost-to-go fields of ``rows`` (1-D long) for their current maps and goals."""
        plans = [self.field_for(row, self.blind_cost) for row in rows.tolist()]  # once per episode: not hot
        self.install(rows, plans, [self.blind_cost] * len(plans))

    def field_for(self, row: int, blind_cost: float, blocked: np.ndarray | None = None):
        """(cost-to-go, blind cells) of env ``row``'s map (:meth:`known_map`) and goal at ``blind_cost``."""
        landmarks, mask = self.known_map()
        return cost_to_go(
            landmarks[row].cpu().numpy()[mask[row].cpu().numpy()],
            self.base.bounds[row].cpu().numpy(),
            self.goal[row].cpu().numpy(),
            self.resolution,
            self.clearance,
            self.visibility_range,
            self.min_landmarks,
            blind_cost,
            with_blind=True,
            blocked=blocked,
        )

    def start_cell(self, row: int) -> tuple[int, int]:
        """(row, column) of the grid cell env ``row``'s robot plans from (:meth:`start_positions`)."""
        start = self.start_positions(torch.tensor([row]))[0].cpu().numpy()
        cell = np.floor((start - self.base.bounds[row, :2].cpu().numpy()) / self.resolution).astype(int)
        return int(cell[1]), int(cell[0])

    def install(self, rows: torch.Tensor, plans: list[tuple[np.ndarray, np.ndarray]], blind_costs: list[float]) -> None:
        """Follow ``plans`` ((cost-to-go, blind cells) per row of ``rows``, planned at ``blind_costs``)
        from now on: fields, cell costs, the planned route's blind length, the margin cap, no_path."""
        base = self.base
        fields = [field for field, _ in plans]
        costs = [np.where(np.isfinite(f), 1.0 + c * blind, np.inf) for (f, blind), c in zip(plans, blind_costs)]
        blind_lengths = [
            planned_blind_length(f, blind, self.start_cell(row), self.resolution)
            for (f, blind), row in zip(plans, rows.tolist())
        ]
        self.field = self._store(self.field, rows, fields)
        self.cell_cost = self._store(self.cell_cost, rows, costs)
        self.origin[rows] = base.bounds[rows, :2]
        self.planned_goal[rows] = self.goal[rows]
        start = self.lookup(self.start_positions(rows)[:, None], rows)[:, 0]
        self.no_path[rows] = ~torch.isfinite(start)
        self.planned_blind_length[rows] = torch.tensor(blind_lengths, device=start.device, dtype=torch.float32)
        # the goal's own clearance beyond the planner's, less a cell: a margin up to it never blocks the goal
        landmarks, mask = self.known_map()
        nearest = torch.linalg.vector_norm(landmarks[rows] - self.goal[rows, None], dim=-1)
        nearest = nearest.masked_fill(~mask[rows], torch.inf).amin(-1)
        self.margin_cap[rows, 0] = (nearest - self.clearance - self.resolution).clamp_min(0.0)

    @staticmethod
    def _store(grids: torch.Tensor, rows: torch.Tensor, new: list[np.ndarray]) -> torch.Tensor:
        """``grids`` (B, H, W) with ``rows`` replaced by ``new`` (padded with inf; grown to the largest)."""
        height = max(grids.shape[1], *(f.shape[0] for f in new))
        width = max(grids.shape[2], *(f.shape[1] for f in new))
        if (height, width) != tuple(grids.shape[1:]):
            grown = torch.full((grids.shape[0], height, width), float("inf"), device=grids.device)
            grown[:, : grids.shape[1], : grids.shape[2]] = grids
            grids = grown
        for row, grid in zip(rows.tolist(), new):
            padded = np.full((height, width), np.inf, dtype=np.float32)
            padded[: grid.shape[0], : grid.shape[1]] = grid
            grids[row] = torch.from_numpy(padded).to(grids.device)
        return grids

    @staticmethod
    def _cell_values(grids: torch.Tensor, column: torch.Tensor, row: torch.Tensor) -> torch.Tensor:
        """``grids`` (B, H, W) at the integer cells (``column``, ``row``) (B, M); inf off the grid."""
        height, width = grids.shape[1:]
        on_grid = (column >= 0) & (column < width) & (row >= 0) & (row < height)
        flat = row.clamp(0, height - 1) * width + column.clamp(0, width - 1)
        values = grids.reshape(grids.shape[0], -1).gather(1, flat)
        return torch.where(on_grid, values, torch.inf)

    def lookup(
        self, points: torch.Tensor, rows: torch.Tensor | slice = slice(None), grids: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Cost-to-go (B, N) at ``points`` (B, N, 2) of the fields of ``rows`` (or of ``grids``, a
        field of the same layout such as ``cell_cost``); inf off the grid."""
        field, origin = (self.field if grids is None else grids)[rows], self.origin[rows]
        cell = ((points - origin[:, None]) / self.resolution).floor().long()
        return self._cell_values(field, cell[..., 0], cell[..., 1])

    def interpolated_cost_to_go(self, points: torch.Tensor) -> torch.Tensor:
        """Cost-to-go (B, N) at ``points`` (B, N, 2), bilinear between the four nearest cell centres
        where all four are free, else the cell's own value (inf where blocked or off the grid, as
        :meth:`lookup`). The cell's value is a staircase of 0.25 m steps: a follower scoring its
        rollouts on it turns to whichever cell edge a rollout happens to cross, and zig-zags about
        its route."""
        b, n = points.shape[:2]
        where = (points - self.origin[:, None]) / self.resolution - 0.5  # in cell-centre units
        low = where.floor()
        frac = where - low
        column = (low[..., 0].long()[..., None] + self.corner_offsets[0]).reshape(b, -1)  # (B, 4 N)
        row = (low[..., 1].long()[..., None] + self.corner_offsets[1]).reshape(b, -1)
        corners = self._cell_values(self.field, column, row).reshape(b, n, 4)  # one gather for all four
        fx, fy = frac[..., 0], frac[..., 1]
        c00, c01, c10, c11 = corners.unbind(-1)
        blend = (c00 * (1 - fx) + c01 * fx) * (1 - fy) + (c10 * (1 - fx) + c11 * fx) * fy
        cell_value = self.lookup(points)
        free = torch.isfinite(corners).all(-1) & torch.isfinite(cell_value)
        return torch.where(free, blend, cell_value)

    def known_map(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The landmarks (B, L, 2) m and their mask (B, L) the planner plans on and keeps clear of."""
        raise NotImplementedError

    def known_goal(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The goal (B, 2) m the planner drives to."""
        raise NotImplementedError

    def start_positions(self, rows: torch.Tensor) -> torch.Tensor:
        """(N, 2) m: where the robots of ``rows`` plan from (their no_path and planned route)."""
        raise NotImplementedError

    def replan(self, tensordict: TensorDictBase) -> None:
        """Plan the rows whose episode is new (goals are drawn anew per episode)."""
        stale = ~(self.goal == self.planned_goal).all(-1)
        if stale.any():  # host read: only to notice new episodes, which plan on the host anyway
            self.plan(stale.nonzero().squeeze(-1))

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.base is None:
            raise RuntimeError(f"{self.name} plans on its env's map: bind(env) before the first step")
        self.goal = self.known_goal(tensordict)
        self.replan(tensordict)
        return self.follow(tensordict)

    def follow(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Write ``action`` (the first action of the best rollout from ``pose_estimate`` on the
        installed fields) and ``no_path``."""
        landmarks, landmark_mask = self.known_map()
        actions = self.action_table.shape[0]
        pose = tensordict.get("pose_estimate")  # (B, 3): the belief, never the truth
        b = pose.shape[0]
        first = torch.arange(actions, device=pose.device).repeat_interleave(actions)  # (C,) C = A * A
        held = torch.arange(actions, device=pose.device).repeat(actions)
        poses = pose[:, None, :].expand(b, len(first), 3).reshape(-1, 3)
        goal = self.goal[:, None, :]  # (B, 1, 2): the robot knows its goal
        if self.belief_margin > 0:  # the obstacles grown by the belief's spread, never over the goal
            spread = position_std(tensordict.get("pose_covariance"))  # (B, 1) m
            margin = torch.minimum(self.belief_margin * spread, self.margin_cap)
        blocked = torch.zeros(b, len(first), dtype=torch.bool, device=pose.device)
        grown = torch.zeros_like(blocked)  # blocked only by the belief margin
        score = torch.full((b, len(first)), torch.inf, device=pose.device)
        driven = torch.zeros(b, len(first), device=pose.device)  # cost of the cells passed so far
        previous = poses[:, :2].reshape(b, -1, 2)
        for step in range(self.lookahead_steps):  # a few fixed steps, batched over envs and rollouts
            command = self.action_table[first if step == 0 else held].repeat(b, 1)
            poses = unicycle_step(poses, command[:, 0], command[:, 1], self.dt)
            points = poses[:, :2].reshape(b, -1, 2)
            value = self.interpolated_cost_to_go(points) if self.smooth_field else self.lookup(points)
            blocked |= ~torch.isfinite(value)
            if self.belief_margin > 0:
                nearest = torch.cdist(points, landmarks).masked_fill(~landmark_mask[:, None], torch.inf)
                grown |= nearest.amin(-1) < self.clearance + margin
            # the move's cost: its length at the cost of the cell it leaves (the plan's cost per m)
            length = torch.linalg.vector_norm(points - previous, dim=-1)
            driven = driven + length * self.lookup(previous, grids=self.cell_cost).nan_to_num(posinf=1e6)
            previous = points
            # the last metre: the straight distance to the goal, so a rollout through it beats one beside it
            # (the stop needs the believed distance well under goal_tolerance when the belief is wide)
            gap = torch.linalg.vector_norm(points - goal, dim=-1)
            value = torch.where(gap < APPROACH_RADIUS, torch.minimum(gap, value), value)
            # stop the rollout here: what it drove so far plus the cost-to-go from here
            score = torch.minimum(score, driven + value)
        hard = torch.where(blocked, torch.inf, score)
        score = torch.where(grown, torch.inf, hard)
        best = score.argmin(-1)
        # the margin blocks every rollout (the belief sits against an obstacle): keep to the hard obstacles;
        # everything blocked even so: take the rollout whose end is least bad
        best = torch.where(torch.isfinite(score.amin(-1)), best, hard.argmin(-1))
        best = torch.where(torch.isfinite(hard.amin(-1)), best, value.nan_to_num(posinf=1e9).argmin(-1))
        tensordict.set("action", first[best])
        tensordict.set("no_path", self.no_path[:, None].clone())
        return tensordict


class CoastalPlanner(GridPlanner, PrivilegedPolicy):
    """The grid planner on the true map (PRIVILEGED: the map's landmarks and the true start; the
    follower still drives from the believed pose). Arguments: :class:`GridPlanner`'s."""

    def bind(self, env) -> None:
        super().bind(env)
        self.goal = self.known_goal(None)  # plans can be made before the first step (each step sets it again)

    def known_map(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The true map: landmarks (B, L, 2) m and mask (B, L)."""
        return self.base.landmarks, self.base.landmark_mask

    def known_goal(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The env's goal (B, 2) m (the robot knows its goal; the tensordict's ``goal`` is the same)."""
        return self.base.goal

    def start_positions(self, rows: torch.Tensor) -> torch.Tensor:
        """(N, 2) m: the true start (only the plan reads it, the follower drives from the belief)."""
        return self.base.pose[rows, :2]
