"""The stop rule: when the robot declares that it has arrived.

One object makes the decision for the reward while training (:class:`~failsafe_nav.transforms.reward.FailsafeReward`
holds one and calls it) and for the evaluation that scores every confidence from one rollout
(:mod:`failsafe_nav.evaluation.stop_rules` calls :meth:`StopRule.passes_at` on the never-declaring
rollout), so the two can never disagree on what a rule accepts.

Every rule needs the believed goal distance below ``goal_tolerance`` m (the paper's test); with a
confidence c > 0 the belief must also pass c:

- ``exact``: the Gaussian belief's own P(true distance < goal_tolerance) >= c
  (:func:`~failsafe_nav.transforms.arrival.arrival_probability`, the full 2x2 covariance; NaN, a
  covariance that is not positive semi-definite, passes no confidence);
- ``bound``: the believed distance below :func:`confident_tolerance`, a conservative margin from the
  belief's largest standard deviation (the project's rule before 2026-12, kept to reproduce old figures).

c = 0 is the paper's plain rule under either test: it reads no belief.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from failsafe_nav.devices import host_reads_are_free
from failsafe_nav.localisation.uncertainty import position_std
from failsafe_nav.transforms.arrival import arrival_probability

ARRIVAL_TESTS = ("exact", "bound")  # how a confidence is tested (reward.arrival_test)


def confident_tolerance(goal_tolerance: float, goal_confidence: float, spread: torch.Tensor) -> torch.Tensor:
    """The believed goal distance (B, 1) below which P(true distance < ``goal_tolerance``) >=
    ``goal_confidence`` is guaranteed under a Gaussian position belief whose largest standard
    deviation is ``spread`` (B, 1) m: ``goal_tolerance - spread * sqrt(-2 ln(1 - goal_confidence))``.

    Conservative: the disc of radius tol - d round the believed position lies inside the goal
    disc, and an isotropic Gaussian of the largest variance puts the least mass in it,
    1 - exp(-(tol - d)^2 / (2 spread^2)) (exact for an isotropic belief centred on the goal).
    Zero spread or zero confidence give back the paper's test, d < goal_tolerance.
    """
    margin = math.sqrt(-2.0 * math.log1p(-goal_confidence)) if goal_confidence > 0 else 0.0
    return goal_tolerance - margin * spread


@dataclass(frozen=True)
class StopRule:
    """Declare arrival when the believed goal distance is below ``goal_tolerance`` (m) and the
    belief passes ``confidence`` under ``test`` (``exact`` or ``bound``; c = 0: the paper's rule).

    Reads ``goal_distance`` (B, 1) and, for c > 0, ``pose_estimate`` (B, 3), ``goal`` (B, 2) and
    ``pose_covariance`` (B, 3, 3) of a step's tensordict.
    """

    goal_tolerance: float = 0.5
    confidence: float = 0.0
    test: str = "exact"

    def __post_init__(self):
        if self.test not in ARRIVAL_TESTS:
            raise ValueError(f"arrival_test={self.test!r} is not allowed: expected one of {', '.join(ARRIVAL_TESTS)}")
        if not 0.0 <= self.confidence < 1.0:
            raise ValueError(f"a stop confidence must be in [0, 1), got {self.confidence:g}")

    @property
    def name(self) -> str:
        """``plain`` for the paper's rule, else ``c=0.8`` (``c=0.8,bound`` under the bound test)."""
        if self.confidence == 0:
            return "plain"
        return f"c={self.confidence:g}" + ("" if self.test == "exact" else f",{self.test}")

    def reads_belief(self) -> bool:
        return self.confidence > 0

    def inside(self, td: TensorDictBase) -> torch.Tensor:
        """(B, 1) bool: the believed goal distance is below ``goal_tolerance``."""
        return td.get("goal_distance") < self.goal_tolerance

    def arrival_probability(self, td: TensorDictBase) -> torch.Tensor:
        """(B,): the belief's P(true distance < ``goal_tolerance``) at this step (NaN: not PSD)."""
        offset = td.get("pose_estimate")[:, :2] - td.get("goal")
        return arrival_probability(offset, td.get("pose_covariance"), self.goal_tolerance)

    def passes(self, td: TensorDictBase) -> torch.Tensor:
        """(B, 1) bool: this rule declares arrival at this step."""
        inside = self.inside(td)
        if self.confidence == 0:
            return inside
        if self.test == "bound":
            spread = position_std(td.get("pose_covariance"))
            return td.get("goal_distance") < confident_tolerance(self.goal_tolerance, self.confidence, spread)
        if not host_reads_are_free(inside):  # the whole batch: a row count would wait for the device
            return inside & (self.arrival_probability(td) >= self.confidence)[:, None]  # NaN never passes
        # on the CPU a row count costs nothing: the quadrature for the rows inside the radius alone
        # (the others cannot declare), the same numbers row for row; 4% of the main job's loop
        rows = inside[:, 0].nonzero().squeeze(-1)
        passes = torch.zeros_like(inside)
        if len(rows):
            offset = td.get("pose_estimate")[rows, :2] - td.get("goal")[rows]
            probability = arrival_probability(offset, td.get("pose_covariance")[rows], self.goal_tolerance)
            passes[rows, 0] = probability >= self.confidence  # NaN never passes
        return passes

    def passes_at(self, td: TensorDictBase, confidences: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Every confidence of ``confidences`` (R,) at once under this rule's tolerance and test:
        (B, R) bool, the rule at each confidence declares at this step (a 0 is the plain rule), and
        the belief's arrival probability (B,) (NaN where the covariance is not PSD)."""
        inside = self.inside(td)  # (B, 1)
        probability = self.arrival_probability(td)
        if self.test == "bound":  # confident_tolerance at every confidence: (B, 1) spread against (R,) margins
            margins = torch.sqrt(-2.0 * torch.log1p(-confidences.double())).float().to(inside.device)
            spread = position_std(td.get("pose_covariance"))
            passes = td.get("goal_distance") < self.goal_tolerance - margins * spread
        else:
            passes = inside & (probability[:, None] >= confidences.to(probability.device))
        plain = (confidences == 0).to(inside.device)
        return torch.where(plain, inside, passes), probability


def check_confidences(confidences: Sequence[float], key: str = "eval.stop_confidences") -> list[float]:
    """The list as floats; ValueError in one line naming ``key`` where a value is outside [0, 1)."""
    values = [float(c) for c in confidences]
    bad = [c for c in values if not 0.0 <= c < 1.0]
    if bad:
        raise ValueError(f"{key}: every confidence must be in [0, 1), got {bad[0]:g}")
    return values
