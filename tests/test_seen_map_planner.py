"""The seen-map planner: the coastal planner on the robot's own map, reading nothing privileged."""

import math
from types import SimpleNamespace

import pytest
import torch
from tensordict import TensorDict

from failsafe_nav.agents.planner import CoastalPlanner
from failsafe_nav.agents.seen_map_planner import ENV_READS, STEP_READS, SeenMapPlanner
from failsafe_nav.config import load_config
from failsafe_nav.evaluation import run_episodes
from failsafe_nav.localisation.base import Localiser
from failsafe_nav.pipeline import make_env
from failsafe_nav.transforms.mapped_landmarks import sighted_positions

EPISODES, SEED = 8, 3


class Guarded:
    """``obj`` with only the ``allowed`` attributes readable: any other read fails the test."""

    def __init__(self, obj, allowed):
        self.__dict__.update(_obj=obj, _allowed=set(allowed))

    @property
    def __class__(self):  # isinstance sees the wrapped object's class
        return type(self._obj)

    def __getattr__(self, name):
        if name not in self._allowed:
            raise AssertionError(f"read {name} of {type(self._obj).__name__}")
        return getattr(self._obj, name)


class ThroughRobotView:
    """Drives ``planner`` with the env seen only through :data:`ENV_READS` and the localiser's map,
    and each step's tensordict cut to :data:`STEP_READS`."""

    def __init__(self, planner):
        self.planner = planner

    def bind(self, env) -> None:
        localisers = [Guarded(t, ("estimated_landmarks",)) for t in env.transform if isinstance(t, Localiser)]
        self.planner.bind(SimpleNamespace(base_env=Guarded(env.base_env, ENV_READS), transform=localisers))

    def __call__(self, tensordict):
        out = self.planner(tensordict.select(*(key for key in STEP_READS if key in tensordict.keys())))
        tensordict.set("action", out["action"])
        tensordict.set("no_path", out["no_path"])
        return tensordict


def _env(localiser: str):
    cfg = load_config([f"localiser={localiser}", "agent=seen_map_planner"])
    return make_env(cfg, num_envs=EPISODES, seed=SEED, device="cpu"), cfg


@pytest.mark.parametrize("localiser", ["ekf_slam", "ground_truth"])
def test_the_seen_map_planner_reads_nothing_privileged(localiser):
    env, cfg = _env(localiser)
    steps = 80  # long enough to map, replan and drive (the length check below), shorter than an episode
    free = run_episodes(env, SeenMapPlanner(), SEED, steps)
    viewed = run_episodes(env, ThroughRobotView(SeenMapPlanner()), SEED, steps)
    # the same episodes step for step: what it reads through the view is all it ever read
    for key in ("outcome", "length", "path_length", "return"):
        assert torch.equal(free[key], viewed[key]), key
    assert free["length"].float().mean() > 20  # it drove (a planner that never moves would pass too)
    # the view bites: the privileged planner reads the true map through it and is stopped
    with pytest.raises(AssertionError, match=r"read (goal|landmarks|pose) of LandmarkNavEnv"):
        run_episodes(env, ThroughRobotView(CoastalPlanner()), SEED, 5)


def test_it_plans_on_the_landmarks_seen_so_far_and_never_blocks_unseen_space():
    env, cfg = _env("ekf_slam")
    planner = SeenMapPlanner()
    run_episodes(env, planner, SEED, 3)
    means, known = planner.known_map()
    sim = env.base_env
    true_count = sim.landmark_mask.sum(-1)
    assert (known.sum(-1) < true_count).all(), "the robot saw the whole map at once: the test shows nothing"
    assert torch.equal(planner.planned_count, known.sum(-1))  # planned on the map as it is now
    assert not planner.no_path.any()
    # an unseen true landmark is free space to the plan: the field is finite at its position
    for row in range(EPISODES):
        seen_at = means[row, known[row]]
        true = sim.landmarks[row, sim.landmark_mask[row]]
        unseen = torch.cdist(true, seen_at).amin(-1) > 2.0 if len(seen_at) else torch.ones(len(true), dtype=torch.bool)
        cost = planner.lookup(true[unseen][None], torch.tensor([row]))[0]
        inside = (true[unseen] > sim.bounds[row, :2] + 2).all(-1) & (true[unseen] < sim.bounds[row, 2:] - 2).all(-1)
        assert torch.isfinite(cost[inside]).all(), row


def test_a_scan_seen_from_the_believed_pose_puts_each_landmark_where_the_pose_says():
    td = TensorDict(
        {
            "pose_estimate": torch.tensor([[1.0, 2.0, math.pi / 2]]),
            "landmark_range": torch.tensor([[3.0, 2.0]]),
            "landmark_bearing": torch.tensor([[0.0, -math.pi / 2]]),
            "landmark_visible": torch.tensor([[True, False]]),
        },
        [1],
    )
    where, seen = sighted_positions(td)
    torch.testing.assert_close(where[0, 0], torch.tensor([1.0, 5.0]))  # 3 m straight ahead (north)
    torch.testing.assert_close(where[0, 1], torch.tensor([3.0, 2.0]))  # 2 m to the right (east)
    assert seen.tolist() == [[True, False]]


def test_under_a_localiser_without_a_map_it_averages_its_own_sightings():
    env, cfg = _env("ground_truth")
    planner = SeenMapPlanner()
    run_episodes(env, planner, SEED, 5)
    means, known = planner.known_map()
    assert planner.localiser is None and known.any()
    sim = env.base_env
    # seen through the true pose: each known slot is its true landmark up to the range noise
    error = torch.linalg.vector_norm(means - sim.landmarks, dim=-1)[known]
    assert float(error.max()) < 0.5, float(error.max())
