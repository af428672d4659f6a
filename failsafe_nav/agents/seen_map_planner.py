"""A planner with the robot's own information: the coastal planner on the map the robot has built.

NOT PRIVILEGED. The coastal planner (:mod:`failsafe_nav.agents.planner`) plans on the true map; this
one plans with the same cost (path length plus ``blind_cost`` per m that sees fewer than
``min_landmarks`` landmarks) and follows with the same receding-horizon follower and the same stop,
but on the landmarks the robot has mapped so far: the localiser's own estimated positions
(:meth:`~failsafe_nav.localisation.base.Localiser.estimated_landmarks`), or, under a localiser that
keeps no map (ground truth, dead reckoning), each landmark slot's sightings projected through the
believed pose and averaged. Space it has not seen is free and charged as blind (no known landmark
sees it), never blocked. It replans a row when that row's map gains a landmark and every
``replan_every`` steps (the estimated positions move as the filter refines them).

What it reads, and nothing else (``tests/test_planner.py`` drives it through an env view that raises
on any other read): from each step's tensordict ``pose_estimate``, ``pose_covariance``, ``goal`` and,
without a localiser map, the scan (``landmark_range``, ``landmark_bearing``, ``landmark_visible``);
from the env the arena ``bounds`` (the robot knows its arena, as it knows its goal), ``num_envs`` and
``device``; from the localiser its map. So the gap between it and the coastal planner is what
knowing the map is worth; the gap between it and a learned policy is what a policy could learn with
the information it has.
"""

from __future__ import annotations

from typing import Annotated

import torch
from tensordict import TensorDictBase

from failsafe_nav.agents.planner import GridPlanner
from failsafe_nav.arguments import at_least, checked
from failsafe_nav.localisation.base import Localiser
from failsafe_nav.transforms.mapped_landmarks import add_sightings

# the env attributes the planner may read: the arena and the batch layout (never the map or the pose)
ENV_READS = ("bounds", "num_envs", "device")
# the tensordict entries it may read: the belief, the goal and the scan
STEP_READS = ("pose_estimate", "pose_covariance", "goal", "landmark_range", "landmark_bearing", "landmark_visible")


def own_map_of(env) -> Localiser | None:
    """The env chain's localiser where it keeps a map of its own (:meth:`Localiser.estimated_landmarks`
    answers; asked after the env's reset), else None."""
    localiser = next((t for t in env.transform if isinstance(t, Localiser)), None)
    if localiser is None or localiser.estimated_landmarks() is None:
        return None
    return localiser


class SeenMapPlanner(GridPlanner):
    """The coastal planner's cost and follower on the robot's own map (see the module docstring).

    Args:
        replan_every: steps between replans of a row whose map did not grow (it replans at once when
            it grows, and at each new episode).
        Other arguments: :class:`~failsafe_nav.agents.planner.GridPlanner`'s.

    ``no_path`` is always false: on a partial map the robot cannot know that no route exists (it
    keeps driving, and the episode ends as any learned policy's would). ``planned_blind_length``
    (B,) m is the blind length of the route planned at each episode's start, on the map known then.
    """

    @checked
    def __init__(self, replan_every: Annotated[int, at_least(1)] = 10, name: str = "seen_map_planner", **kwargs):
        super().__init__(name=name, **kwargs)
        self.replan_every = int(replan_every)

    def bind(self, env) -> None:
        super().bind(env)  # reads num_envs and device only
        self.localiser = own_map_of(env)
        b, device = self.base.num_envs, self.base.device
        self.position = torch.zeros(b, 2, device=device)  # the believed position this step
        self.map_means = torch.zeros(b, 0, 2, device=device)  # grown to the scan's slots on the first step
        self.map_known = torch.zeros(b, 0, dtype=torch.bool, device=device)
        self.sighting_sum = torch.zeros(b, 0, 2, device=device)  # without a localiser map: per slot
        self.sighting_count = torch.zeros(b, 0, device=device)
        self.sighting_spread = torch.zeros(b, 0, device=device)
        self.planned_count = torch.full((b,), -1, dtype=torch.long, device=device)
        self.steps_since_plan = torch.zeros(b, dtype=torch.long, device=device)

    def known_map(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The robot's own map this step: means (B, M, 2) m and known mask (B, M)."""
        return self.map_means, self.map_known

    def known_goal(self, tensordict: TensorDictBase) -> torch.Tensor:
        return tensordict.get("goal")

    def start_positions(self, rows: torch.Tensor) -> torch.Tensor:
        """(N, 2) m: the believed positions of ``rows`` now (a replan starts where the robot believes it is)."""
        return self.position[rows]

    def update_map(self, tensordict: TensorDictBase, new_episode: torch.Tensor) -> None:
        """This step's map: the localiser's, or the running mean of each slot's sightings (cleared for
        the rows of ``new_episode`` (B,) bool)."""
        if self.localiser is not None:
            means, known = self.localiser.estimated_landmarks()
            self.map_means, self.map_known = means.clone(), known.clone()
            return
        self.sighting_sum, self.sighting_count, self.sighting_spread = add_sightings(
            self.sighting_sum, self.sighting_count, self.sighting_spread, tensordict, new_episode
        )
        self.map_known = self.sighting_count > 0
        self.map_means = self.sighting_sum / self.sighting_count.clamp_min(1.0)[..., None]

    def replan(self, tensordict: TensorDictBase) -> None:
        """Plan the rows whose episode is new, whose map gained a landmark, or whose plan is
        ``replan_every`` steps old, on the map known now."""
        self.position = tensordict.get("pose_estimate")[:, :2]
        new_episode = ~(self.goal == self.planned_goal).all(-1)
        self.update_map(tensordict, new_episode)
        count = self.map_known.sum(-1)
        due = new_episode | (count != self.planned_count) | (self.steps_since_plan >= self.replan_every)
        if due.any():  # host work (Dijkstra per row), as the coastal planner's once per episode
            rows = due.nonzero().squeeze(-1)
            first_plan_blind_length = self.planned_blind_length.clone()
            self.plan(rows)
            self.planned_blind_length = torch.where(new_episode, self.planned_blind_length, first_plan_blind_length)
            self.no_path[rows] = False  # the robot cannot know there is no route (see the class docstring)
            self.planned_count[rows] = count[rows]
            self.steps_since_plan[rows] = 0
        self.steps_since_plan += 1
