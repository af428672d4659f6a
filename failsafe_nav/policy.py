"""Loading a trained greedy policy."""

from __future__ import annotations

from omegaconf import OmegaConf
from torchrl.data import Categorical

from failsafe_nav.agents import make_actor
from failsafe_nav.training.checkpoint import BEST, load_checkpoint
from failsafe_nav.transforms.binning import observation_size as state_size


def load_policy(checkpoint_path, env=None, device="cpu"):
    """The greedy QValueActor saved in ``checkpoint_path``, in eval mode. A run dir gives its
    ``best.pt`` (best validation success), else its ``latest.pt``.

    With ``env``, the observation size and action count are checked against it.
    """
    return policy_from_checkpoint(load_checkpoint(checkpoint_path, device, prefer=BEST), env, device)


def policy_from_checkpoint(state: dict, env=None, device="cpu"):
    """The greedy QValueActor of an already loaded checkpoint ``state`` (see :func:`load_policy`)."""
    cfg = OmegaConf.create(state["config"])
    observation_size = state_size(cfg.env.n_bins, bool(cfg.env.get("observe_uncertainty", False)))
    num_actions = len(cfg.env.linear_velocities) * len(cfg.env.angular_velocities)
    if env is not None:
        env_obs = env.observation_spec["observation"].shape[-1]
        env_actions = env.action_spec_unbatched.n
        if (env_obs, env_actions) != (observation_size, num_actions):
            raise ValueError(
                f"checkpoint expects observation size {observation_size} and {num_actions} actions; "
                f"the env has {env_obs} and {env_actions}"
            )
    actor = make_actor(cfg.agent, observation_size, Categorical(num_actions, device=device), device)
    actor.load_state_dict(state["actor"])
    return actor.eval()
