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

from failsafe_nav.arguments import ConfigError, import_class
from failsafe_nav.capabilities import Capabilities, is_planner
from failsafe_nav.devices import host_reads_are_free

# what ``agent._target_`` means when a config has none: checkpoints written before agents were
# selectable by class, and DQN options written without one
DEFAULT_AGENT = "failsafe_nav.agents.dqn.DQNAgent"


class LossTerm(abc.ABC):
    """A term that joins an agent's loss on every gradient step: a privileged teacher's imitation
    (``training/teacher.py``) is one. The agent computes its RL loss and the scores the term reads
    (:meth:`Agent.rl_loss`, :meth:`Agent.imitation_scores`) and asks the term for the step's whole
    loss (:meth:`Agent.step_loss`); the term knows nothing of the algorithm, the agent nothing of it."""

    # per-step keys of the collector's batch the term reads: the agent keeps them in every batch it
    # learns from (its replay buffer, its sequences, its on-policy batch)
    keys: tuple[str, ...] = ()

    def check(self, agent: Agent) -> None:  # noqa: B027  (optional hook)
        """Refuse, in one line, an agent this term cannot join (before any training)."""

    @abc.abstractmethod
    def loss(self, agent: Agent, batch: TensorDictBase, frames: int, logs: dict) -> torch.Tensor | None:
        """The loss of one gradient step on ``batch`` (``frames`` collected so far), built from the
        agent's :meth:`~Agent.rl_loss` and :meth:`~Agent.imitation_scores`; None: no gradient this
        step. Scalars to log go into ``logs``."""

    def state_dict(self) -> dict:
        """What an exact resume needs of the term's own training state (none by default)."""
        return {}

    def load_state_dict(self, state: dict) -> None:  # noqa: B027  (optional hook)
        pass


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
    # what the class can do (failsafe_nav/capabilities.py): a subclass whose actor's per-action scores
    # an imitation term can read names their key (imitation_scores)
    capabilities = Capabilities(trains=True)
    # the term that joins each gradient step's loss (add_loss_term), and the per-step keys it reads
    loss_term: LossTerm | None = None
    carried_keys: tuple[str, ...] = ()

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

    # -- the loss of a gradient step (what a loss term builds on) ----------------------------
    def add_loss_term(self, term: LossTerm) -> None:
        """Join ``term`` to every gradient step from now on (the trainer adds a teacher's); the keys it
        reads stay in every batch the agent learns from."""
        term.check(self)
        self.loss_term = term
        self.carried_keys = tuple(dict.fromkeys([*self.carried_keys, *term.keys]))

    def rl_loss(self, batch: TensorDictBase, weights: torch.Tensor | float | None = None, logs=None) -> torch.Tensor:
        """The agent's own RL loss on ``batch``: its mean over the samples, or with ``weights`` (one
        per sample, or a number for all) the mean of each sample's loss times its weight. Scalars to
        log go into ``logs``. Needed by agents that take a loss term (:meth:`step_loss`)."""
        raise NotImplementedError(f"{type(self).__name__} has no rl_loss(): a loss term cannot join it")

    def imitation_scores(self, batch: TensorDictBase) -> torch.Tensor:
        """The actor's per-action scores (..., A) on ``batch``'s states, with gradient: what an
        imitation term reads (the key ``capabilities.imitation_scores`` names)."""
        raise NotImplementedError(f"{type(self).__name__} has no imitation_scores(): it cannot imitate")

    def step_loss(self, batch: TensorDictBase, frames: int, logs: dict) -> torch.Tensor | None:
        """The loss of one gradient step on ``batch``: :meth:`rl_loss`, or what the loss term (a
        teacher's imitation) makes of it; None where the step has no gradient."""
        if self.loss_term is None:
            return self.rl_loss(batch, None, logs)
        return self.loss_term.loss(self, batch, frames, logs)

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
    def memory_parts(cls, cfg: DictConfig, carried_bytes: int = 0) -> list[tuple[str, float, str]]:
        """The agent's large allocations for the start-up memory check (a replay buffer), each as
        (what, bytes, the config keys that drive it); ``carried_bytes`` per stored frame for the keys
        a loss term has it keep."""
        return []

    @classmethod  # noqa: B027  (optional hook)
    def check_config(cls, cfg: DictConfig) -> None:
        """Rules of the agent's config that span groups (raise :class:`ConfigError` naming the key)."""


ADAM_KERNELS = ("fused", "foreach")


def adam(parameters, lr: float, kernel: str = "foreach") -> torch.optim.Adam:
    """Adam with one of torch's faster kernels (``kernel`` in :data:`ADAM_KERNELS`).

    ``foreach`` (multi-tensor): on CPU torch picks its per-parameter loop by default, which gives
    the same numbers bit for bit (tests/test_agents.py) in 2.5x the time at the paper's network
    (1.4 against 0.55 ms a step). ``fused`` (one pass over each tensor): 0.13-0.16 against
    0.50-0.68 ms a step again, but it rounds otherwise (about 1e-8 apart after tens of steps), so a
    seeded run takes other actions from then on (docs/performance.md)."""
    if kernel not in ADAM_KERNELS:
        raise ValueError(f"Adam kernel {kernel!r}: one of {', '.join(ADAM_KERNELS)}")
    return torch.optim.Adam(parameters, lr=lr, **{kernel: True})


def gradient_step(optimiser: torch.optim.Optimizer, loss: torch.Tensor, parameters=None, max_norm=None):
    """One optimiser step on ``loss``: gradients zeroed (to None), back-propagated, their norm clipped
    to ``max_norm`` over ``parameters`` where given, and the step; returns the norm before clipping
    (a tensor; None without clipping). Every agent's update and ADVISOR's auxiliary actor take it."""
    optimiser.zero_grad(set_to_none=True)
    loss.backward()
    grad_norm = clip_grad_norm(parameters, max_norm) if max_norm is not None else None
    optimiser.step()
    return grad_norm


def clip_grad_norm(parameters, max_norm: float) -> torch.Tensor:
    """``torch.nn.utils.clip_grad_norm_`` (its two halves, the same numbers to the bit), less its
    multiplication when it would multiply by exactly 1: torch always multiplies every gradient
    by ``min(1, max_norm / (norm + 1e-6))`` so as not to read the device; on the CPU the test is
    free and saves a pass over the gradients (DQN's norm stays far under its clip: 0.1-0.2
    against 10 over the main job). NaN or inf norms still multiply, as torch does."""
    parameters = list(parameters)
    norm = torch.nn.utils.get_total_norm([p.grad for p in parameters if p.grad is not None])
    if host_reads_are_free(norm) and float(max_norm / (norm + 1e-6)) >= 1.0:  # torch's coefficient, clamped to 1
        return norm
    torch.nn.utils.clip_grads_with_norm_(parameters, max_norm, norm)
    return norm


def whole_batches(frames: int, frames_per_batch: int) -> int:
    """``frames`` rounded up to whole collector batches."""
    return -(-frames // frames_per_batch) * frames_per_batch


def agent_target(agent_cfg: DictConfig | dict) -> str:
    return agent_cfg.get("_target_") or DEFAULT_AGENT


def agent_class(agent_cfg: DictConfig | dict, key: str = "agent") -> type:
    """The class ``agent._target_`` names (DQN without one), importable and callable."""
    return import_class(agent_target(agent_cfg), key)


def learning_agent_class(agent_cfg: DictConfig, key: str = "agent") -> type[Agent]:
    """:func:`agent_class`, refused in one line unless it is an :class:`Agent` (an oracle planner
    plans and is only evaluated)."""
    cls = agent_class(agent_cfg, key)
    if isinstance(cls, type) and issubclass(cls, Agent):
        return cls
    name = agent_cfg.get("name", "?")
    if is_planner(cls):
        raise ConfigError(
            f"agent={name} is an oracle planner and needs no training: python -m failsafe_nav.evaluate agent={name} ..."
        )
    raise ConfigError(
        f"{key}._target_={agent_target(agent_cfg)!r} is not a subclass of {Agent.__module__}.Agent: "
        "training needs its policy, actor and learn()"
    )


def make_agent(agent_cfg: DictConfig, env, device, cls: type[Agent] | None = None) -> Agent:
    """The agent ``agent_cfg`` selects (``cls``, where the caller resolved it already), sized from
    the specs of the env chain it learns in (as TorchRL's sota scripts do: the chain is the one
    source of the observation size and actions)."""
    cls = cls or learning_agent_class(agent_cfg)
    size, _ = env_sizes_of(env)
    return cls(agent_cfg, size, env.action_spec_unbatched.to(device), device)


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
