"""Observation and reward transforms."""

from failsafe_nav.transforms.arrival import arrival_probability
from failsafe_nav.transforms.binning import LandmarkBinning, bin_landmarks
from failsafe_nav.transforms.mapped_landmarks import MappedLandmarkBinning, map_observation
from failsafe_nav.transforms.relative_goal import RelativeGoal, relative_goal
from failsafe_nav.transforms.reward import TERMINATION_CAUSES, BeliefReward, FailsafeReward
from failsafe_nav.transforms.stop_rule import StopRule, confident_tolerance

__all__ = [
    "arrival_probability",
    "LandmarkBinning",
    "bin_landmarks",
    "MappedLandmarkBinning",
    "map_observation",
    "RelativeGoal",
    "relative_goal",
    "BeliefReward",
    "FailsafeReward",
    "confident_tolerance",
    "StopRule",
    "TERMINATION_CAUSES",
]
