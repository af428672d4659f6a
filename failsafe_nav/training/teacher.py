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

from failsafe_nav.agents.base import Agent, LossTerm, adam, agent_class, gradient_step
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
from failsafe_nav.capabilities import capabilities_of
from failsafe_nav.config.validate import not_privileged

# what the teacher reads besides the true map: the belief it would follow (as in evaluation)
TEACHER_INPUTS = ("pose_estimate", "pose_covariance")
# what a batch holds for every step while a teacher teaches
TEACHER_ACTION = "teacher_action"  # (B,) index: the teacher's label of the visited state
TEACHER_DROVE = "teacher_drove"  # (B,) bool: the DAgger mixture took the teacher's action at this step
LABEL_BYTES = 8  # a stored label (int64), per frame of a replay buffer (the start-up memory check)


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
        if not capabilities_of(policy).privileged:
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
        policy = node.get("policy")
        if not (hasattr(policy, "get") and policy.get("_target_")):  # one with a _target_ is checked on typing
            raise not_privileged(f"{key}.policy", repr(policy))
        agent, name = agent_class(cfg.agent), cfg.agent.get("name", "?")
        if not (isinstance(agent, type) and issubclass(agent, Agent)):
            raise ConfigError(
                f"{key}={node.get('name', '?')} with agent={name}: an oracle planner learns nothing, so there is "
                "nothing to teach (teacher=none, or a learning agent: agent=dqn, agent=ppo)"
            )
        if capabilities_of(agent).imitation_scores is None:
            raise ConfigError(no_imitation(name, key))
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


def no_imitation(agent_name: str, key: str = "teacher") -> str:
    """The one line refusing a teacher to an agent whose actor's scores no imitation term can read."""
    return (
        f"agent={agent_name} has no imitation term: a teacher needs an agent whose capabilities name its "
        f"imitation_scores (agent=dqn, drqn or ppo), or {key}=none"
    )


def imitation_loss(kind: str, scores: torch.Tensor, labels: torch.Tensor, margin: float, per_state: bool):
    """The imitation term of scores of ``kind`` (:data:`~failsafe_nav.capabilities.IMITATION_SCORES`)
    against the teacher's ``labels``: DQfD's large margin on Q-values, the cross-entropy on logits.
    Returns its mean over the states and, with ``per_state``, each state's term (else None)."""
    if kind == "action_value":
        margins = large_margin(scores, labels, margin)
        return margins.mean(), margins
    labels = labels.long()
    if not per_state:
        return F.cross_entropy(scores, labels), None
    each = F.cross_entropy(scores, labels, reduction="none")
    return each.mean(), each


def large_margin(action_value: torch.Tensor, teacher_action: torch.Tensor, margin: float) -> torch.Tensor:
    """DQfD's supervised term (Hester et al. 2018) per state: max_a [Q(s, a) + margin * (a != a_E)] -
    Q(s, a_E), zero once the teacher's action a_E leads every other by ``margin``. ``action_value``
    (..., A), ``teacher_action`` (...) indices; the result (...)."""
    expert = teacher_action.long().unsqueeze(-1)
    penalty = torch.full_like(action_value, margin).scatter(-1, expert, 0.0)
    return (action_value + penalty).amax(-1) - action_value.gather(-1, expert).squeeze(-1)


def large_margin_loss(action_value: torch.Tensor, teacher_action: torch.Tensor, margin: float) -> torch.Tensor:
    """:func:`large_margin`'s mean over the batch."""
    return large_margin(action_value, teacher_action, margin).mean()


class Imitation(LossTerm):
    """The teacher's term in any agent's loss (:class:`~failsafe_nav.agents.base.LossTerm`): each
    gradient step's loss is the agent's RL loss plus the imitation term of its actor's scores against
    the teacher's labels at the schedule's weight (:func:`imitation_loss`); with ADVISOR the two mixed
    per state, ``(1 - lambda) * RL + lambda * imitation`` (``RL + lambda * imitation`` with
    ``advisor_keeps_rl``); without ``reinforcement``, imitation alone. An on-policy agent's RL terms
    count on the steps it drove itself. The agent needs only ``rl_loss`` and ``imitation_scores``."""

    def __init__(self, teacher: Teacher, agent: Agent):
        capabilities = capabilities_of(agent)
        if capabilities.imitation_scores is None:
            raise ConfigError(no_imitation(agent.config.get("name", "?")))
        self.teacher = teacher
        self.kind = capabilities.imitation_scores
        self.on_policy = capabilities.on_policy
        self.keys = (TEACHER_ACTION, TEACHER_DROVE) if self.on_policy else (TEACHER_ACTION,)
        self.advisor = teacher.make_advisor(agent.observation_size, agent.action_spec.n, agent.device)

    def loss(self, agent: Agent, batch: TensorDictBase, frames: int, logs: dict) -> torch.Tensor | None:
        weight = self.teacher.weight(frames)
        labels = batch.get(TEACHER_ACTION)
        mix = None  # ADVISOR's per-state imitation weight lambda, where the term counts this step
        if weight > 0 and self.advisor is not None:
            advice, logs["advisor_loss"] = self.advisor.weights(batch.get("observation"), labels)
            logs["advisor_weight"] = advice.mean()
            mix = weight * advice
        terms = []
        if self.teacher.reinforcement:
            own, share = batch, None  # share: each sample's RL weight (None: the agent's plain mean)
            if self.advisor is not None:
                share = 1 - mix if mix is not None and not self.teacher.advisor_keeps_rl else 1.0
            if self.on_policy:  # a step the teacher drove has no log-probability under the student
                student = ~batch.get(TEACHER_DROVE)
                own = batch[student]
                share = share[student] if isinstance(share, torch.Tensor) else share
            if not self.on_policy or own.numel() > 1:
                terms.append(agent.rl_loss(own, share, logs))
        if weight > 0:
            scores = agent.imitation_scores(batch)
            mean, each = imitation_loss(self.kind, scores, labels, self.teacher.margin, per_state=mix is not None)
            logs["imitation_loss"] = mean.detach()
            terms.append(weight * mean if mix is None else (mix * each).mean())
        return sum(terms[1:], terms[0]) if terms else None

    def agreement(self, batch: TensorDictBase) -> torch.Tensor:
        """The share of a collected batch's steps where the student's own choice (its greedy action
        on the scores it acted with) is the teacher's label."""
        greedy = batch.get(self.kind).argmax(-1)
        return (greedy == batch.get(TEACHER_ACTION)).float().mean()

    def state_dict(self) -> dict:
        """ADVISOR's auxiliary actor (none without it)."""
        return {"advisor": self.advisor.checkpoint()} if self.advisor is not None else {}

    def load_state_dict(self, state: dict) -> None:
        if self.advisor is not None:
            if "advisor" not in state:
                raise ConfigError("the checkpoint holds no ADVISOR actor: its run had teacher.weighting=schedule")
            self.advisor.restore(state["advisor"])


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
        gradient_step(self.optimiser, loss)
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
