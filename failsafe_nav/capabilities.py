"""What a policy or agent class can do, declared once on the class and read everywhere that asks.

Validation (a teacher must be privileged, a reference must need no training), the trainer (an oracle
planner is refused; a teacher needs an imitation term), evaluation (a planner loads no checkpoint)
and the teacher (an on-policy agent's RL terms count on its own steps only) read
:func:`capabilities_of` instead of asking a class's ancestry or ad hoc attributes. Free of torch, so
the config layer can read it at start-up.
"""

from __future__ import annotations

import dataclasses

# the scores an agent's imitation term can read, by the key its actor writes them under: DQN's
# Q-values take the large-margin loss of DQfD, a policy's logits the cross-entropy (training/teacher.py)
IMITATION_SCORES = ("action_value", "logits")


@dataclasses.dataclass(frozen=True)
class Capabilities:
    """Args:
    trains: learns from collected batches (an :class:`~failsafe_nav.agents.base.Agent`); False for a
        planner, which is evaluated without a checkpoint and may serve as a reference.
    privileged: reads the true map of the env it drives (an oracle planner): only such a policy may
        teach, and its figures are labelled ORACLE.
    on_policy: learns from the batch its own policy collected (PPO): a step a teacher drove carries
        no log-probability of it, so its RL terms count on its own steps only.
    imitation_scores: the key of its actor's per-action scores that a teacher's imitation term reads
        (one of :data:`IMITATION_SCORES`), or None: it cannot learn from a teacher.
    """

    trains: bool = False
    privileged: bool = False
    on_policy: bool = False
    imitation_scores: str | None = None

    def __post_init__(self):
        if self.imitation_scores is not None and self.imitation_scores not in IMITATION_SCORES:
            expected = ", ".join(IMITATION_SCORES)
            raise ValueError(f"imitation_scores={self.imitation_scores!r}: expected one of {expected}")


NOTHING = Capabilities()  # a class that declares none: it trains on nothing, teaches nothing


def capabilities_of(cls_or_instance) -> Capabilities:
    """The :class:`Capabilities` a class (or an instance of it) declares, :data:`NOTHING` without."""
    declared = getattr(cls_or_instance, "capabilities", None)
    return declared if isinstance(declared, Capabilities) else NOTHING


def is_planner(cls_or_instance) -> bool:
    """It declares that it needs no training (a planner: evaluated without a checkpoint, usable as a
    reference); a class that declares nothing is not one."""
    declared = getattr(cls_or_instance, "capabilities", None)
    return isinstance(declared, Capabilities) and not declared.trains
