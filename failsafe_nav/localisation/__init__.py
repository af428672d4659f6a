"""Localisers (config group ``localiser``): transforms that write ``pose_estimate`` and ``pose_covariance``."""

from failsafe_nav.localisation.base import Localiser
from failsafe_nav.localisation.dead_reckoning import DeadReckoningLocaliser
from failsafe_nav.localisation.ekf_slam import EKFSLAMLocaliser
from failsafe_nav.localisation.ground_truth import GroundTruthLocaliser
from failsafe_nav.localisation.particle_filter import ParticleFilterLocaliser

__all__ = ["Localiser", "DeadReckoningLocaliser", "EKFSLAMLocaliser", "GroundTruthLocaliser", "ParticleFilterLocaliser"]
