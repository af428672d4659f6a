"""The agent seam: what the generic training loop asks of a learning agent.

An agent option (``conf/agent/<name>.yaml``) names its class with ``_target_``; the class derives from
:class:`Agent` and is built from its config node, the observation size, the unbatched action spec
and the device. The loop (``training/trainer.py``) collects batches with :attr:`Agent.policy`, hands
each one to :meth:`Agent.learn`, validates and saves :attr:`Agent.actor`, and checkpoints
:meth:`Agent.state_dict`; nothing in it knows which algorithm runs.
"""

from __future__ import annotations

import abc
from typing import Any

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Categorical
from torchrl.envs import Transform

from failsafe_nav.arguments import ConfigError

# what ``agent._target_`` means when a config has none: checkpoints written before agents were
# selectable by class, and DQN options written without one
DEFAULT_AGENT = "failsafe_nav.agents.dqn.DQNAgent"

# what a batch holds for every step while a teacher teaches (training/teacher.py)
TEACHER_ACTION = "teacher_action"  # (B,) index: the teacher's label of the visited state
TEACHER_DROVE = "teacher_drove"  # (B,) bool: the DAgger mixture took the teacher's action at this step


class Agent(abc.ABC):
    """A learning agent over the env chain's ``observation`` and its index ``action``.

    Subclasses set :attr:`actor` (greedy: validation, ``best.pt``, :func:`~failsafe_nav.load_policy`)
    and :attr:`policy` (exploring: what the collector runs), and implement :meth:`learn`.
    Everything else has a default that fits a stateless, transform-free agent.
    """

    actor: TensorDictModuleBase
    policy: TensorDictModuleBase
    # the dataclass that types the agent's ``agent`` node (keys, types, annotated checks), beside the
    # class: a subclass inherits its parent's, or names its own (a subclass of it) to add options;
    # None leaves the node untyped
    config_class: type | None = None
    # False while a resume has nothing left to train (set before load_state_dict): no warning then
    # about state the checkpoint left out
    continues_training: bool = True
    # True where learn() has an imitation term for a privileged teacher's labels (training/teacher.py)
    learns_from_teacher: bool = False
    # the teacher whose labels (``teacher_action`` in each batch) learn() imitates: set by teach()
    teacher = None
    # ADVISOR's auxiliary actor where the teacher weighs its term per state (teacher.weighting=advisor)
    advisor = None

    def __init__(self, config: DictConfig, observation_size: int, action_spec: Categorical, device: torch.device):
        self.config = config
        self.observation_size = observation_size
        self.action_spec = action_spec
        self.device = torch.device(device)

    # -- what the loop calls ------------------------------------------------------------------
    @abc.abstractmethod
    def learn(self, batch: TensorDictBase, frames: int) -> dict[str, torch.Tensor]:
        """Learn from one collector batch (envs x steps), after ``frames`` frames collected in all;
        returns scalars to log (tensors, read only when logged)."""

    @classmethod
    def make_actor(
        cls, config: DictConfig, observation_size: int, action_spec: Categorical, device
    ) -> TensorDictModuleBase:
        """The greedy actor alone (to load saved weights into), without the training parts."""
        raise NotImplementedError(f"{cls.__name__} does not build a greedy actor on its own")

    @classmethod
    def env_transforms(cls, config: DictConfig) -> list[Transform]:
        """Transforms the agent's modules need at the end of every env chain it acts in (a recurrent
        policy's primer and ``InitTracker``): training, validation and evaluation alike."""
        return []

    @classmethod
    def training_transforms(cls, config: DictConfig) -> list[Transform]:
        """Transforms at the end of the chain the trainer collects from, and there only: keys that
        training may read and a policy may not (an asymmetric critic's ``privileged_state``)."""
        return []

    def teach(self, teacher) -> None:
        """Learn from ``teacher``'s labels (a :class:`~failsafe_nav.training.teacher.Teacher`) from now
        on: each batch then holds ``teacher_action`` and ``teacher_drove`` for every step."""
        if not self.learns_from_teacher:
            raise ConfigError(f"agent={self.config.get('name', '?')} has no imitation term for a teacher")
        self.teacher = teacher
        self.advisor = teacher.make_advisor(self.observation_size, self.action_spec.n, self.device)

    def advised_weights(self, batch: TensorDictBase, weight: float, out: dict) -> torch.Tensor | None:
        """With ADVISOR (:meth:`teach`): each state's imitation weight ``weight * w`` (``w`` from the
        auxiliary actor, which learns from this batch's labels too; logged as ``advisor_weight`` and
        ``advisor_loss`` in ``out``); None without it, where ``weight`` holds for every state."""
        if self.advisor is None:
            return None
        advice, out["advisor_loss"] = self.advisor.weights(batch.get("observation"), batch.get(TEACHER_ACTION))
        out["advisor_weight"] = advice.mean()
        return weight * advice

    def rl_share(self, mix: torch.Tensor | None) -> torch.Tensor | None:
        """Each state's weight of the RL loss beside imitation weights ``mix``: ADVISOR's ``1 - mix``,
        or None (full weight) without ADVISOR, without imitation, or with ``advisor_keeps_rl``."""
        if mix is None or self.teacher.advisor_keeps_rl:
            return None
        return 1 - mix

    def teaching_state(self) -> dict:
        """The part of :meth:`state_dict` a teacher adds: ADVISOR's auxiliary actor."""
        return {"advisor": self.advisor.checkpoint()} if self.advisor is not None else {}

    def load_teaching_state(self, state: dict) -> None:
        if self.advisor is not None:
            if "advisor" not in state:
                raise ConfigError("the checkpoint holds no ADVISOR actor: its run had teacher.weighting=schedule")
            self.advisor.restore(state["advisor"])

    def collector_kwargs(self, frames: int, frames_per_batch: int) -> dict[str, Any]:
        """Extra arguments of the TorchRL collector, given the ``frames`` already collected."""
        return {}

    def scalars(self) -> dict[str, float]:
        """Values the loop logs under ``train/`` beside the episode statistics (exploration rate...)."""
        return {}

    def state_dict(self, finished: bool = False) -> dict:
        """Everything beyond the actor's weights that an exact resume needs; ``finished`` (the run
        is over) may leave out what only an unfinished run needs, such as a replay buffer."""
        return {}

    def load_state_dict(self, state: dict) -> None:  # noqa: B027  (optional hook: a stateless agent has none)
        """Restore :meth:`state_dict`."""

    @classmethod
    def memory_parts(cls, cfg: DictConfig) -> list[tuple[str, float, str]]:
        """The agent's large allocations for the start-up memory check (a replay buffer), each as
        (what, bytes, the config keys that drive it)."""
        return []

    @classmethod  # noqa: B027  (optional hook)
    def check_config(cls, cfg: DictConfig) -> None:
        """Rules of the agent's config that span groups (raise :class:`ConfigError` naming the key)."""


def adam(parameters, lr: float) -> torch.optim.Adam:
    """Adam with torch's multi-tensor (foreach) implementation: on CPU torch picks its
    per-parameter loop by default, which gives the same numbers bit for bit (tests/test_agents.py)
    in 2.5x the time at the paper's network (1.4 against 0.55 ms a step, docs/performance.md)."""
    return torch.optim.Adam(parameters, lr=lr, foreach=True)


def whole_batches(frames: int, frames_per_batch: int) -> int:
    """``frames`` rounded up to whole collector batches."""
    return -(-frames // frames_per_batch) * frames_per_batch


def agent_target(agent_cfg: DictConfig | dict) -> str:
    return agent_cfg.get("_target_") or DEFAULT_AGENT


def agent_class(agent_cfg: DictConfig | dict, key: str = "agent") -> type:
    """The class ``agent._target_`` names (DQN without one), importable and callable."""
    from failsafe_nav.arguments import import_class

    return import_class(agent_target(agent_cfg), key)


def learning_agent_class(agent_cfg: DictConfig, key: str = "agent") -> type[Agent]:
    """:func:`agent_class`, refused in one line unless it is an :class:`Agent` (an oracle planner
    plans and is only evaluated)."""
    cls = agent_class(agent_cfg, key)
    if isinstance(cls, type) and issubclass(cls, Agent):
        return cls
    name = agent_cfg.get("name", "?")
    if getattr(cls, "needs_training", True) is False:
        raise ConfigError(
            f"agent={name} is an oracle planner and needs no training: python -m failsafe_nav.evaluate agent={name} ..."
        )
    raise ConfigError(
        f"{key}._target_={agent_target(agent_cfg)!r} is not a subclass of {Agent.__module__}.Agent: "
        "training needs its policy, actor and learn()"
    )


def env_sizes(cfg: DictConfig) -> tuple[int, Categorical]:
    """The observation size and the unbatched action spec the env chain of ``cfg`` has."""
    from failsafe_nav.transforms.binning import observation_size

    size = observation_size(cfg.env.n_bins, bool(cfg.env.get("observe_uncertainty", False)))
    return size, Categorical(len(cfg.env.linear_velocities) * len(cfg.env.angular_velocities))


def make_agent(cfg: DictConfig, device) -> Agent:
    """The agent ``cfg.agent`` selects, sized for the env chain of ``cfg``."""
    cls = learning_agent_class(cfg.agent)
    size, action_spec = env_sizes(cfg)
    return cls(cfg.agent, size, action_spec.to(device), device)


def env_sizes_of(env) -> tuple[int, int | None]:
    """The observation size and the action count (None for a non-index action spec) of an env chain."""
    return env.observation_spec["observation"].shape[-1], getattr(env.action_spec_unbatched, "n", None)


def check_fits(agent: Agent, env) -> None:
    """Refuse an agent whose observation size or action count differs from ``env``'s, in one line."""
    env_size, env_actions = env_sizes_of(env)
    if (agent.observation_size, agent.action_spec.n) != (env_size, env_actions):
        raise ConfigError(
            f"agent={agent.config.get('name', '?')} acts on observations of size {agent.observation_size} with "
            f"{agent.action_spec.n} actions; the env chain has {env_size} and "
            f"{env_actions if env_actions is not None else env.action_spec_unbatched}: check env.n_bins, "
            "env.observe_uncertainty and the velocities"
        )
