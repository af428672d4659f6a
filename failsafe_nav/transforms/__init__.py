"""Observation and reward transforms."""

from failsafe_nav.transforms.binning import LandmarkBinning, bin_landmarks
from failsafe_nav.transforms.relative_goal import RelativeGoal, relative_goal
from failsafe_nav.transforms.reward import TERMINATION_CAUSES, BeliefReward, FailsafeReward, confident_tolerance

__all__ = [
    "LandmarkBinning",
    "bin_landmarks",
    "RelativeGoal",
    "relative_goal",
    "BeliefReward",
    "FailsafeReward",
    "confident_tolerance",
    "TERMINATION_CAUSES",
]
