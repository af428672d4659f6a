"""A privileged teacher for any learning agent: DAgger (Ross, Gordon & Bagnell 2011) with RL on top.

The teacher is an oracle planner (``teacher.policy``: it reads the true map) that labels every state
the student visits while training: ``teacher_action``, what it would do there. Who drives is a
beta-mixture, per env and step: the teacher with probability ``beta``, which falls linearly from
``beta_init`` to ``beta_end`` over ``beta_anneal_frames``, the student's own exploring policy
otherwise. The student learns from the aggregated labels with the agent's imitation term (DQN: the
large-margin loss of DQfD, Hester et al. 2018; PPO: cross-entropy), weighted by a ``weight`` that
falls linearly from ``weight_init`` to ``weight_end`` over ``weight_anneal_frames``, beside its
reinforcement-learning loss (``reinforcement=false``: imitation only, "DAgger only").

With ``weighting=advisor`` the weight adapts per state as in ADVISOR (Weihs et al. 2021, "Bridging
the imitation gap by adaptive insubordination"): an auxiliary actor on the student's observation,
trained by imitation alone (:class:`Advisor`), tells where the student's inputs let it follow the
teacher; there the imitation term counts, and where they do not (the imitation gap: the teacher acts
on the true map) the RL loss takes over: per state ``lambda = weight * w``, loss ``(1 - lambda) * RL +
lambda * imitation``.

The teacher never drives an evaluation or a validation, and ``best.pt`` and ``load_policy`` hold
the student's actor only, which reads ``observation`` and nothing privileged. Both schedules are
functions of the frames collected, so an exact resume needs nothing beyond the checkpoint's
frame count, the RNG states and the agent's replay buffer (which holds the labels).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from failsafe_nav.agents.base import TEACHER_ACTION, TEACHER_DROVE, adam
from failsafe_nav.agents.planner import PrivilegedPolicy
from failsafe_nav.arguments import (
    ConfigError,
    at_least,
    checked,
    non_empty,
    non_negative,
    one_of,
    positive,
    probability,
)
from failsafe_nav.config.validate import not_privileged

# what the teacher reads besides the true map: the belief it would follow (as in evaluation)
TEACHER_INPUTS = ("pose_estimate", "pose_covariance")


def linear_schedule(start: float, end: float, frames: int, anneal_frames: int) -> float:
    """``start`` moving linearly to ``end`` over the first ``anneal_frames`` frames, then ``end``."""
    progress = min(max(frames, 0) / anneal_frames, 1.0)
    return start + (end - start) * progress


def advisor_conflict(weighting: str, reinforcement: bool, weight_init: float, weight_end: float, prefix: str = ""):
    """The one line refusing settings ADVISOR cannot run with (``prefix`` before each key), or None."""
    if weighting != "advisor":
        return None
    if not reinforcement:
        return (
            f"{prefix}weighting=advisor with {prefix}reinforcement=false: ADVISOR hands the states the student "
            "cannot imitate to the RL loss, so it needs it (reinforcement=true, or weighting=schedule)"
        )
    if max(weight_init, weight_end) > 1:
        return (
            f"{prefix}weight_init={weight_init}, {prefix}weight_end={weight_end} with {prefix}weighting=advisor: "
            "ADVISOR mixes the terms as 1 - lambda and lambda, so both weights must lie in [0, 1]"
        )
    return None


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
        weighting: "schedule" (the weight alone, every state alike) or "advisor" (times ADVISOR's
            per-state weight, the terms mixed as ``1 - lambda`` and ``lambda``: weights in [0, 1]).
        advisor_alpha: ADVISOR's sharpness: a state where the auxiliary actor gives the teacher's
            action probability p weighs ``p ** advisor_alpha`` (4: p = 0.9 weighs 0.66, p = 0.5 0.06).
        advisor_hidden_sizes, advisor_lr: the auxiliary actor's MLP and its Adam step size.
        advisor_keeps_rl: keep the RL loss at full weight in every state, ADVISOR's weight scaling the
            imitation term alone (``RL + lambda * imitation``, not ADVISOR's ``1 - lambda`` mixture).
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
        weighting: Annotated[str, one_of("schedule", "advisor")] = "schedule",
        advisor_alpha: Annotated[float, positive()] = 4.0,
        advisor_hidden_sizes: Annotated[Sequence[int], non_empty()] = (256, 256),
        advisor_lr: Annotated[float, positive()] = 0.0003,
        advisor_keeps_rl: bool = False,
        name: str = "teacher",
    ):
        if not isinstance(policy, PrivilegedPolicy):
            raise not_privileged("teacher.policy", type(policy).__name__)
        conflict = advisor_conflict(weighting, reinforcement, weight_init, weight_end)
        if conflict:
            raise ConfigError(conflict)
        self.policy = policy
        self.beta_init, self.beta_end, self.beta_anneal_frames = float(beta_init), float(beta_end), beta_anneal_frames
        self.weight_init, self.weight_end = float(weight_init), float(weight_end)
        self.weight_anneal_frames = weight_anneal_frames
        self.margin, self.reinforcement, self.name = float(margin), bool(reinforcement), name
        self.weighting, self.advisor_alpha, self.advisor_lr = weighting, float(advisor_alpha), float(advisor_lr)
        self.advisor_hidden_sizes = [int(size) for size in advisor_hidden_sizes]
        self.advisor_keeps_rl = bool(advisor_keeps_rl)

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
        conflict = advisor_conflict(node.weighting, node.reinforcement, node.weight_init, node.weight_end, f"{key}.")
        if conflict:
            raise ConfigError(conflict)

    def beta(self, frames: int) -> float:
        """The probability that the teacher drives a step, after ``frames`` frames collected."""
        return linear_schedule(self.beta_init, self.beta_end, frames, self.beta_anneal_frames)

    def weight(self, frames: int) -> float:
        """The imitation term's weight after ``frames`` frames collected."""
        return linear_schedule(self.weight_init, self.weight_end, frames, self.weight_anneal_frames)

    def make_advisor(self, observation_size: int, num_actions: int, device) -> Advisor | None:
        """The auxiliary actor of ``weighting=advisor`` for a student of these sizes (None otherwise)."""
        if self.weighting != "advisor":
            return None
        sizes, alpha, lr = self.advisor_hidden_sizes, self.advisor_alpha, self.advisor_lr
        return Advisor(observation_size, num_actions, sizes, alpha, lr, device)


class Advisor(torch.nn.Module):
    """ADVISOR's auxiliary actor (Weihs et al. 2021): a policy on the student's own ``observation``,
    trained by imitation (cross-entropy on the teacher's labels) alone. Its probability p of the
    teacher's action in a state is how far the student's inputs can follow the teacher there, and
    ADVISOR's weight is ``exp(-alpha * cross_entropy) = p ** alpha``. The paper's auxiliary actor is a
    head on the student's encoder; this one has its own network and optimiser, so the student's
    gradients stay those of its own loss (and its actor, ``best.pt``, is unchanged by the option)."""

    def __init__(
        self, observation_size: int, num_actions: int, hidden_sizes: Sequence[int], alpha: float, lr: float, device
    ):
        from torchrl.modules import MLP

        super().__init__()
        self.alpha = alpha
        self.network = MLP(
            in_features=observation_size,
            out_features=num_actions,
            num_cells=list(hidden_sizes),
            activation_class=torch.nn.ReLU,
            device=device,
        )
        self.optimiser = adam(self.network.parameters(), lr)

    def weights(self, observation: torch.Tensor, teacher_action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """ADVISOR's weight of each state (shaped like ``teacher_action``, in (0, 1], no gradient), from
        the auxiliary actor as it stands, which then takes one step on these labels; and that step's
        cross-entropy (nats, the mean over the states)."""
        logits = self.network(observation)
        labels = teacher_action.long()
        cross_entropy = F.cross_entropy(
            logits.reshape(-1, logits.shape[-1]), labels.reshape(-1), reduction="none"
        ).reshape(labels.shape)
        weight = torch.exp(-self.alpha * cross_entropy.detach())
        loss = cross_entropy.mean()
        self.optimiser.zero_grad(set_to_none=True)
        loss.backward()
        self.optimiser.step()
        return weight, loss.detach()

    def checkpoint(self) -> dict:
        """What an exact resume needs: the network and its optimiser."""
        return {"network": self.network.state_dict(), "optimiser": self.optimiser.state_dict()}

    def restore(self, state: dict) -> None:
        self.network.load_state_dict(state["network"])
        self.optimiser.load_state_dict(state["optimiser"])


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
