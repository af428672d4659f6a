"""The oracle: the estimate is the simulator's true pose."""

from __future__ import annotations

from failsafe_nav.localisation.base import Localiser


class GroundTruthLocaliser(Localiser):
    """Copies the true ``pose`` into ``pose_estimate`` (what most mapless-navigation work assumes)."""

    def __init__(self):
        super().__init__()
        self.in_keys = ["pose"]

    def initialise(self, rows, start_pose, tensordict):
        pass

    def update(self, tensordict):
        pass

    def outputs(self, tensordict):
        return {self.out_key: tensordict.get("pose").clone()}
