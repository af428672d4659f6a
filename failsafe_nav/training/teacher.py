"""A privileged teacher for any learning agent: DAgger (Ross, Gordon & Bagnell 2011) with RL on top.

The teacher is an oracle planner (``teacher.policy``: it reads the true map) that labels every state
the student visits while training: ``teacher_action``, what it would do there. Who drives is a
beta-mixture, per env and step: the teacher with probability ``beta``, which falls linearly from
``beta_init`` to ``beta_end`` over ``beta_anneal_frames``, the student's own exploring policy
otherwise. The student learns from the aggregated labels with the agent's imitation term (DQN: the
large-margin loss of DQfD, Hester et al. 2018; PPO: cross-entropy), weighted by a ``weight`` that
falls linearly from ``weight_init`` to ``weight_end`` over ``weight_anneal_frames``, beside its
reinforcement-learning loss (``reinforcement=false``: imitation only, "DAgger only").

The teacher never drives an evaluation or a validation, and ``best.pt`` and ``load_policy`` hold
the student's actor only, which reads ``observation`` and nothing privileged. Both schedules are
functions of the frames collected, so an exact resume needs nothing beyond the checkpoint's
frame count, the RNG states and the agent's replay buffer (which holds the labels).
"""

from __future__ import annotations

from typing import Annotated, Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from failsafe_nav.agents.base import TEACHER_ACTION, TEACHER_DROVE
from failsafe_nav.agents.planner import PrivilegedPolicy
from failsafe_nav.arguments import ConfigError, at_least, checked, non_negative, positive, probability
from failsafe_nav.config.validate import not_privileged

# what the teacher reads besides the true map: the belief it would follow (as in evaluation)
TEACHER_INPUTS = ("pose_estimate", "pose_covariance")


def linear_schedule(start: float, end: float, frames: int, anneal_frames: int) -> float:
    """``start`` moving linearly to ``end`` over the first ``anneal_frames`` frames, then ``end``."""
    progress = min(max(frames, 0) / anneal_frames, 1.0)
    return start + (end - start) * progress


class Teacher:
    """A privileged policy with the schedules of its DAgger mixture and of its imitation term.

    Args:
        policy: the privileged (oracle) policy that labels: an oracle planner's option
            (``/agent@policy: coastal_planner`` in the teacher option's defaults).
        beta_init, beta_end: the probability (0-1) that the teacher drives a step, at the start and
            after ``beta_anneal_frames`` frames.
        weight_init, weight_end: the imitation term's weight beside the RL loss, at the start and
            after ``weight_anneal_frames`` frames (0: RL fine-tuning alone from then on).
        margin: the large-margin term's margin (DQN; in the Q-values' scaled-reward units).
        reinforcement: keep the agent's own RL loss (false: imitation only, "DAgger only").
    """

    @checked
    def __init__(
        self,
        policy: Any = None,
        beta_init: Annotated[float, probability()] = 1.0,
        beta_end: Annotated[float, probability()] = 0.0,
        beta_anneal_frames: Annotated[int, at_least(1)] = 200000,
        weight_init: Annotated[float, non_negative()] = 1.0,
        weight_end: Annotated[float, non_negative()] = 0.0,
        weight_anneal_frames: Annotated[int, at_least(1)] = 300000,
        margin: Annotated[float, positive()] = 0.8,
        reinforcement: bool = True,
        name: str = "teacher",
    ):
        if not isinstance(policy, PrivilegedPolicy):
            raise not_privileged("teacher.policy", type(policy).__name__)
        self.policy = policy
        self.beta_init, self.beta_end, self.beta_anneal_frames = float(beta_init), float(beta_end), beta_anneal_frames
        self.weight_init, self.weight_end = float(weight_init), float(weight_end)
        self.weight_anneal_frames = weight_anneal_frames
        self.margin, self.reinforcement, self.name = float(margin), bool(reinforcement), name

    @classmethod
    def check_option(cls, node, cfg, key: str) -> None:
        """Refuse, in one line, a teacher the run cannot use: a policy without a class, an oracle
        planner as the agent (it learns nothing), an agent without an imitation term, a schedule that
        never teaches (:func:`failsafe_nav.config.validate.check_options` calls it at start-up)."""
        from failsafe_nav.agents.base import Agent, agent_class

        policy = node.get("policy")
        if not (hasattr(policy, "get") and policy.get("_target_")):  # one with a _target_ is checked on typing
            raise not_privileged(f"{key}.policy", repr(policy))
        agent, name = agent_class(cfg.agent), cfg.agent.get("name", "?")
        if not (isinstance(agent, type) and issubclass(agent, Agent)):
            raise ConfigError(
                f"{key}={node.get('name', '?')} with agent={name}: an oracle planner learns nothing, so there is "
                "nothing to teach (teacher=none, or a learning agent: agent=dqn, agent=ppo)"
            )
        if not agent.learns_from_teacher:
            raise ConfigError(f"agent={name} has no imitation term: a teacher needs agent=dqn or ppo, or {key}=none")
        if not node.reinforcement and node.weight_init == 0 and node.weight_end == 0:
            raise ConfigError(
                f"{key}.reinforcement=false with {key}.weight_init=0 and {key}.weight_end=0: "
                "the student would learn nothing"
            )

    def beta(self, frames: int) -> float:
        """The probability that the teacher drives a step, after ``frames`` frames collected."""
        return linear_schedule(self.beta_init, self.beta_end, frames, self.beta_anneal_frames)

    def weight(self, frames: int) -> float:
        """The imitation term's weight after ``frames`` frames collected."""
        return linear_schedule(self.weight_init, self.weight_end, frames, self.weight_anneal_frames)


class TeacherMixture(TensorDictModuleBase):
    """The collector's policy while a teacher teaches: the student's exploring policy and the
    teacher both act on every step; ``action`` is the teacher's with probability :attr:`beta` (drawn
    per env from the global torch RNG, on the device: no host read), the student's otherwise;
    ``teacher_action`` and ``teacher_drove`` record the label and who drove. The student's own keys
    (its ``action_log_prob``, ``action_value``) are those of its own choice."""

    def __init__(self, student: TensorDictModuleBase, teacher: Teacher, beta: float):
        super().__init__()
        self.student = student
        self.teacher = teacher
        self.beta = beta
        self.in_keys = list(dict.fromkeys([*student.in_keys, *TEACHER_INPUTS]))
        self.out_keys = list(dict.fromkeys([*student.out_keys, "action", TEACHER_ACTION, TEACHER_DROVE]))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        label = self.teacher.policy(tensordict.select(*TEACHER_INPUTS).clone(False)).get("action")
        tensordict = self.student(tensordict)
        own = tensordict.get("action")
        drove = torch.rand(own.shape, device=own.device) < self.beta
        tensordict.set(TEACHER_ACTION, label.to(own.dtype))
        tensordict.set(TEACHER_DROVE, drove)
        tensordict.set("action", torch.where(drove, label.to(own.dtype), own))
        return tensordict
