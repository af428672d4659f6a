"""Reward and termination: the paper's equation (3), with its case order, and a belief-aware variant."""

from __future__ import annotations

import contextlib
from typing import Annotated

import torch
from tensordict import TensorDictBase
from torchrl.data import Categorical, Composite
from torchrl.envs.transforms import Transform

from failsafe_nav.arguments import at_least, checked, non_negative, one_of, positive, unit_interval_open
from failsafe_nav.localisation.uncertainty import position_std
from failsafe_nav.transforms.stop_rule import ARRIVAL_TESTS, StopRule

# Why an episode ended, written by the reward as ``termination`` (B, 1) int64, an index into this
# tuple: "running" while it goes on. Evaluation, plots and recordings read it instead of
# re-deriving the cause from the last step's flags (a believed arrival with ``lost`` set under a
# reward whose lost case is off is a false goal, not lost).
TERMINATION_CAUSES = ("running", "goal_believed", "collision", "lost", "truncated")


class FailsafeReward(Transform):
    """Per step, the first case that holds:

    1. ``r_lost`` if fewer than ``min_landmarks`` landmarks are visible (only with ``penalise_lost``);
    2. ``r_collision`` on a collision;
    3. ``r_goal`` if the *believed* goal distance is below ``goal_tolerance`` m;
    4. ``distance_factor * (d_{t-1} - d_t)`` with d the believed goal distance (m).

    Terminates on collision, on believed goal, and on lost when ``terminate_on_lost``. Writes
    ``lost``, ``reached_goal`` (believed) and ``success``: the robot *declared* arrival (the episode
    ended by case 3, ``termination`` = ``goal_believed``) and was truly within ``goal_tolerance``
    of the goal. An episode that ends any other way inside the radius (a timeout, a collision, a
    terminal lost) is no success: Habitat's rule, success only at the agent's own STOP.
    ``termination`` (B, 1) says why each episode ended, an index into :data:`TERMINATION_CAUSES`
    taken in the case order above (lost only where it terminates; ``truncated`` when nothing else
    ended it). Place it after the StepCounter.

    Case 3's test is the reward's :attr:`stop_rule`, a
    :class:`~failsafe_nav.transforms.stop_rule.StopRule` of ``goal_tolerance``, ``goal_confidence``
    and ``arrival_test``: with c > 0 the belief must also pass c (``exact``: its own arrival
    probability >= c; ``bound``: a conservative margin); c = 0 is exactly the paper's rule. The
    evaluation that scores every confidence from one rollout calls the same rule, and reads the case
    order (which terminal cases override a declaration) from :meth:`overrides_arrival`.
    """

    @checked
    def __init__(
        self,
        r_lost: float = -300.0,
        r_collision: float = -300.0,
        r_goal: float = 600.0,
        distance_factor: Annotated[float, non_negative()] = 10.0,
        goal_tolerance: Annotated[float, positive()] = 0.5,
        min_landmarks: Annotated[int, at_least(0)] = 2,
        terminate_on_lost: bool = True,
        penalise_lost: bool = True,
        goal_confidence: Annotated[float, unit_interval_open()] = 0.0,
        uncertainty_factor: Annotated[float, non_negative()] = 0.0,
        spread_cost: Annotated[float, non_negative()] = 0.0,
        spread_threshold: Annotated[float, non_negative()] = 0.25,
        arrival_test: Annotated[str, one_of(*ARRIVAL_TESTS)] = "exact",
        clearance_cost: Annotated[float, non_negative()] = 0.0,
        clearance: Annotated[float, positive()] = 2.0,
    ):
        reads_belief = goal_confidence > 0 or uncertainty_factor > 0 or spread_cost > 0
        super().__init__(
            in_keys=["landmark_visible", "collision", "goal_distance", "pose", "goal"]
            + (["pose_estimate", "pose_covariance"] if reads_belief else [])
            + (["landmark_range"] if clearance_cost > 0 else []),
            out_keys=["reward", "lost", "reached_goal", "success", "termination"],
        )
        self.clearance_cost, self.clearance = float(clearance_cost), float(clearance)
        self.uncertainty_factor, self.spread_cost = float(uncertainty_factor), float(spread_cost)
        self.spread_threshold = float(spread_threshold)
        self.goal_confidence, self.arrival_test = float(goal_confidence), arrival_test
        self.stop_rule = StopRule(float(goal_tolerance), self.goal_confidence, arrival_test)
        # False inside never_declaring(), while an evaluation scores every stop rule from one rollout
        # (evaluation/stop_rules.py): the robot then never declares, and the episode runs on to its other ending
        self.declares_arrival = True
        self.r_lost, self.r_collision, self.r_goal = float(r_lost), float(r_collision), float(r_goal)
        self.distance_factor, self.goal_tolerance = float(distance_factor), float(goal_tolerance)
        self.min_landmarks = int(min_landmarks)
        self.terminate_on_lost, self.penalise_lost = bool(terminate_on_lost), bool(penalise_lost)

    def is_lost(self, td: TensorDictBase) -> torch.Tensor:
        """(B, 1): fewer than ``min_landmarks`` landmarks in view."""
        return td.get("landmark_visible").sum(-1, keepdim=True) < self.min_landmarks

    @contextlib.contextmanager
    def never_declaring(self):
        """The arrival test off while inside: the robot never declares."""
        before, self.declares_arrival = self.declares_arrival, False
        try:
            yield self
        finally:
            self.declares_arrival = before

    def has_arrived(self, td: TensorDictBase) -> torch.Tensor:
        """(B, 1): the robot declares arrival: its :attr:`stop_rule` passes (never while
        :attr:`declares_arrival` is off)."""
        if not self.declares_arrival:
            return torch.zeros_like(td.get("goal_distance"), dtype=torch.bool)
        return self.stop_rule.passes(td)

    def overrides_arrival(self, td: TensorDictBase) -> torch.Tensor:
        """(B,) bool: a terminal case that comes before arrival in the case order holds at this
        step (a collision, or lost where it terminates), so a declaration here does not count:
        :meth:`termination` and the stop-rule scoring both read the order from here."""
        overridden = td.get("collision").squeeze(-1)
        if self.terminate_on_lost:
            overridden = overridden | self.is_lost(td).squeeze(-1)
        return overridden

    def _flags(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        return self.is_lost(td), self.has_arrived(td)

    def shaping(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> torch.Tensor:
        """The last case's reward (B, 1): progress towards the goal as the robot believes it, plus
        the belief terms where they are on: ``uncertainty_factor * (sigma_{t-1} - sigma_t)``, a
        reward for tightening the belief (a potential difference: over an episode it sums to the
        change of the spread), and ``- spread_cost * max(0, sigma_t - spread_threshold)``, a cost
        per step of a belief wider than ``spread_threshold`` m; sigma is the belief's largest
        position std (m) from ``pose_covariance``. With ``clearance_cost`` (reward per m per step)
        a landmark in view nearer than ``clearance`` m costs ``clearance_cost * (clearance - r)``,
        r the nearest reading (m, what the range bins hold; a collision is at 1 m): a clearance
        term, not the paper's."""
        previous = tensordict.get("goal_distance", None)
        if previous is None:
            raise KeyError(f"{type(self).__name__} needs 'goal_distance' of the previous step in the input tensordict")
        reward = self.distance_factor * (previous - next_tensordict.get("goal_distance"))
        if self.clearance_cost:
            reward = reward - self.clearance_cost * self.intrusion(next_tensordict)
        if self.uncertainty_factor == 0 and self.spread_cost == 0:
            return reward
        after = position_std(next_tensordict.get("pose_covariance"))
        if self.uncertainty_factor:
            reward = reward + self.uncertainty_factor * (position_std(tensordict.get("pose_covariance")) - after)
        if self.spread_cost:
            reward = reward - self.spread_cost * (after - self.spread_threshold).clamp_min(0.0)
        return reward

    def intrusion(self, td: TensorDictBase) -> torch.Tensor:
        """(B, 1) m: how far the nearest landmark in view is inside ``clearance`` (0 where none is)."""
        ranges = td.get("landmark_range").masked_fill(~td.get("landmark_visible").bool(), float("inf"))
        nearest = (
            ranges.amin(-1, keepdim=True) if ranges.shape[-1] else torch.full_like(td.get("goal_distance"), torch.inf)
        )
        return (self.clearance - nearest).clamp_min(0.0)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        lost, reached = self._flags(next_tensordict)
        collision = next_tensordict.get("collision")
        reward = self.shaping(tensordict, next_tensordict)
        # later cases overwrite earlier ones: the case order of the docstring, first case last
        reward = reward.masked_fill(reached, self.r_goal).masked_fill_(collision, self.r_collision)
        if self.penalise_lost:
            reward = reward.masked_fill_(lost, self.r_lost)

        ends = collision | reached
        if self.terminate_on_lost:
            ends = ends | lost
        terminated = next_tensordict.get("terminated") | ends
        done = next_tensordict.get("done") | terminated
        termination = self.termination(done, reached, collision, lost)
        true_gap = torch.linalg.vector_norm(
            next_tensordict.get("goal") - next_tensordict.get("pose")[:, :2], dim=-1, keepdim=True
        )
        next_tensordict.update(
            {
                "reward": reward,
                "terminated": terminated,
                "done": done,
                "lost": lost,
                "reached_goal": reached,
                # declared and true: a timeout, collision or lost inside the radius is no success
                "success": (termination == TERMINATION_CAUSES.index("goal_believed"))
                & (true_gap < self.goal_tolerance),
                "termination": termination,
            }
        )
        return next_tensordict

    def termination(
        self, done: torch.Tensor, reached: torch.Tensor, collision: torch.Tensor, lost: torch.Tensor
    ) -> torch.Tensor:
        """Why each episode ended (B, 1) int64, an index into :data:`TERMINATION_CAUSES`: the
        first terminal case that holds in the reward's case order, else ``truncated`` where done."""
        cause = torch.full_like(done, TERMINATION_CAUSES.index("running"), dtype=torch.long)
        cause.masked_fill_(done, TERMINATION_CAUSES.index("truncated"))
        cause.masked_fill_(reached, TERMINATION_CAUSES.index("goal_believed"))
        cause.masked_fill_(collision, TERMINATION_CAUSES.index("collision"))
        if self.terminate_on_lost:
            cause.masked_fill_(lost, TERMINATION_CAUSES.index("lost"))
        return cause

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        lost, reached = self._flags(tensordict_reset)
        tensordict_reset.set("lost", lost)
        tensordict_reset.set("reached_goal", reached)
        tensordict_reset.set("success", torch.zeros_like(lost))
        tensordict_reset.set("termination", torch.zeros_like(lost, dtype=torch.long))
        return tensordict_reset

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        for key in ("lost", "reached_goal", "success"):
            observation_spec[key] = Categorical(
                2, (*observation_spec.shape, 1), dtype=torch.bool, device=observation_spec.device
            )
        observation_spec["termination"] = Categorical(
            len(TERMINATION_CAUSES), (*observation_spec.shape, 1), dtype=torch.long, device=observation_spec.device
        )
        return observation_spec


class BeliefReward(FailsafeReward):
    """The paper's cases in the paper's order, with *lost* meaning the localiser's own belief is
    too wide: its largest position standard deviation (from ``pose_covariance``) above
    ``max_position_std`` m, rather than a landmark count. The belief terms of the last case
    (``uncertainty_factor``, ``spread_cost``; see :meth:`FailsafeReward.shaping`) are
    non-terminal: they make a route that keeps the belief tight worth its extra steps where one
    exists, and leave the open crossing the only choice where none does.
    Under ground truth (zero covariance) lost never fires and the rest is :class:`FailsafeReward`.
    ``min_landmarks`` stays a field: the start and goal rules read it.
    """

    @checked
    def __init__(self, *args, max_position_std: Annotated[float, non_negative()] = 0.3, **kwargs):
        super().__init__(*args, **kwargs)
        self.in_keys = [*dict.fromkeys([*self.in_keys, "pose_covariance"])]
        self.max_position_std = float(max_position_std)

    def is_lost(self, td: TensorDictBase) -> torch.Tensor:
        return position_std(td.get("pose_covariance")) > self.max_position_std


def reward_of(env) -> FailsafeReward | None:
    """The reward transform of ``env`` (a TransformedEnv), None where its chain has none."""
    return next((t for t in env.transform if isinstance(t, FailsafeReward)), None)
