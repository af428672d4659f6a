"""The localiser contract, held by a localiser written from scratch as the README describes: its
declared state alone makes resets row-wise, checkpoints exact and reseeding work."""

import torch
from omegaconf import OmegaConf, open_dict

from failsafe_nav import load_config, make_env
from failsafe_nav.localisation import Localiser
from failsafe_nav.pipeline import seed_env
from failsafe_nav.sim.kinematics import unicycle_step
from failsafe_nav.training.memory import estimate
from failsafe_nav.training.snapshot import env_state, load_env_state


class NoisyOdometry(Localiser):
    """Dead reckoning with its own random heading jitter (rad) and a spread growing with the steps."""

    RUNTIME_STATE = ("pose", "steps", "rng")

    def __init__(self, dt: float = 0.25, jitter: float = 0.01):
        super().__init__()
        self.dt, self.jitter = dt, jitter
        self.pose, self.steps, self.rng = torch.zeros(0, 3), torch.zeros(0), torch.Generator().manual_seed(0)

    def allocate(self, batch, tensordict, device):  # the base calls it where no state of this batch exists yet
        self.pose, self.steps = torch.zeros(batch, 3), torch.zeros(batch)

    def initialise(self, rows, start_pose, tensordict):
        self.pose[rows], self.steps[rows] = start_pose, 0.0

    def update(self, tensordict):
        v, w = tensordict.get("odometry").unbind(-1)
        w = w + self.jitter * torch.randn(w.shape, generator=self.rng)
        self.pose, self.steps = unicycle_step(self.pose, v, w, self.dt), self.steps + 1

    def outputs(self, tensordict):
        spread = 0.01 * (self.steps + 1)[:, None, None] * torch.eye(3)
        return {"pose_estimate": self.pose.clone(), "pose_covariance": spread}


def config():
    cfg = load_config(["env.num_envs=4", "recorder=none"])
    with open_dict(cfg):
        cfg.localiser = OmegaConf.create({"_target_": f"{__name__}.NoisyOdometry", "jitter": 0.02})
    return cfg


def rollout(env, td, actions):
    estimates = []
    for action in actions:
        td = env.step(td.set("action", action))["next"]
        estimates.append(td["pose_estimate"].clone())
    return td, torch.stack(estimates)


def test_a_partial_reset_leaves_every_other_row_bit_identical():
    env = make_env(config(), seed=1)
    td = env.reset()
    td, _ = rollout(env, td, torch.randint(0, 5, (6, 4)))
    localiser = env.transform[0]
    before_pose, before_steps = localiser.pose.clone(), localiser.steps.clone()
    reset = torch.tensor([False, True, False, False])
    after = env.reset(td.set("_reset", reset[:, None]))
    kept = ~reset
    assert torch.equal(localiser.pose[kept], before_pose[kept]) and torch.equal(
        localiser.steps[kept], before_steps[kept]
    )
    assert localiser.steps[1] == 0 and torch.equal(localiser.pose[1], env.base_env.pose[1])  # only row 1 restarted
    assert torch.equal(after["pose_estimate"][kept], before_pose[kept])


def test_its_declared_state_resumes_exactly_in_a_new_chain_and_reseed_restarts_its_stream():
    cfg = config()
    env = make_env(cfg, seed=2)
    td, _ = rollout(env, env.reset(), torch.randint(0, 5, (5, 4)))
    saved, saved_td = env_state(env), td.clone()
    actions = torch.randint(0, 5, (7, 4))
    _, straight = rollout(env, td, actions)

    fresh = make_env(cfg, seed=99)
    fresh.reset()
    load_env_state(fresh, saved)
    _, resumed = rollout(fresh, saved_td, actions)
    assert torch.equal(resumed, straight)  # the generator came back too: the jitter is the same draws

    seed_env(fresh, 5)
    first = torch.randn(3, generator=fresh.transform[0].rng)
    seed_env(fresh, 5)
    assert torch.equal(torch.randn(3, generator=fresh.transform[0].rng), first)


def test_the_memory_check_measures_its_declared_state():
    parts = {part.what: part for part in estimate(config())}
    # pose (3 floats) and steps (1 float) per env: 16 bytes, times the working copies and every env
    assert parts["NoisyOdometry"].bytes == 3 * 16 * (4 + 200)
