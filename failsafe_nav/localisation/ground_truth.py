"""The oracle: the estimate is the simulator's true pose."""

from __future__ import annotations

import torch

from failsafe_nav.localisation.base import Localiser


class GroundTruthLocaliser(Localiser):
    """Copies the true ``pose`` into ``pose_estimate`` (what most mapless-navigation work assumes).
    Its ``pose_covariance`` is zero: the estimate is exact, so that is the honest uncertainty."""

    def __init__(self):
        super().__init__()
        self.in_keys = ["pose"]

    def initialise(self, rows, start_pose, tensordict):
        pass

    def update(self, tensordict):
        pass

    def outputs(self, tensordict):
        pose = tensordict.get("pose")
        return {
            self.out_key: pose.clone(),
            self.covariance_key: torch.zeros(*pose.shape, 3, dtype=pose.dtype, device=pose.device),
        }

    def belief(self, tensordict):
        """:meth:`outputs` and a zero ``pose_uncertainty``, without deriving it from the zero covariance."""
        outputs = self.outputs(tensordict)
        pose = outputs[self.out_key]
        outputs[self.uncertainty_key] = torch.zeros(pose.shape[0], 1, dtype=pose.dtype, device=pose.device)
        return outputs
