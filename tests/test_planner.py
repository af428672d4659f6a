"""The oracle planners: cost-to-go on the true map, followed from the believed pose."""

import numpy as np
import pytest
import torch

from failsafe_nav.agents.planner import CoastalPlanner, cost_to_go
from failsafe_nav.config import load_config
from failsafe_nav.evaluation import OUTCOMES, run_episodes
from failsafe_nav.pipeline import make_env

# a wall of landmarks at y = 6 from x = 0 to 20: the line y = 0 is blind, y = 3.5 sees the wall
WALL = np.stack([np.arange(0.0, 21.0, 2.0), np.full(11, 6.0)], -1)
BOUNDS = np.array([-5.0, -8.0, 25.0, 12.0])


def test_cost_to_go_is_the_path_length_on_an_open_map():
    field = cost_to_go(np.zeros((0, 2)), BOUNDS, np.array([20.0, 0.0]), 0.25, 1.4, 5.0, 2, blind_cost=0.0)
    # cell centres every 0.25 m from -4.875: the cell of (0.125, 0.125) is column 20, row 32
    assert field[32, 20] == pytest.approx(20.0, abs=0.3)
    assert np.isinf(field[0, 0])  # within clearance of the bounds
    # the localisability cost makes blind cells dearer: 1 + 3 per m everywhere here
    dear = cost_to_go(np.zeros((0, 2)), BOUNDS, np.array([20.0, 0.0]), 0.25, 1.4, 5.0, 2, blind_cost=3.0)
    assert dear[32, 20] == pytest.approx(4 * field[32, 20], rel=1e-6)


def _greedy_path(field, start, goal, resolution=0.25, origin=BOUNDS[:2]):
    """Cells visited by steepest descent on ``field`` from ``start``: the plan's route."""
    i, j = ((np.array(start)[::-1] - origin[::-1]) / resolution).astype(int)
    path = [(i, j)]
    for _ in range(2000):
        window = field[i - 1 : i + 2, j - 1 : j + 2]
        di, dj = np.unravel_index(np.argmin(window), window.shape)
        if (di, dj) == (1, 1):
            break
        i, j = i + di - 1, j + dj - 1
        path.append((i, j))
    return np.array([[origin[0] + (j + 0.5) * resolution, origin[1] + (i + 0.5) * resolution] for i, j in path])


def test_the_coastal_cost_prefers_the_detour_and_the_shortest_path_does_not():
    goal = np.array([20.0, 0.0])
    coastal = cost_to_go(WALL, BOUNDS, goal, 0.25, 1.4, 5.0, 2, blind_cost=3.0)
    shortest = cost_to_go(WALL, BOUNDS, goal, 0.25, 1.4, 5.0, 2, blind_cost=0.0)
    along_coast = _greedy_path(coastal, (0.0, 0.0), goal)
    straight = _greedy_path(shortest, (0.0, 0.0), goal)
    assert np.abs(straight[:, 1]).max() < 0.5  # the straight line
    middle = along_coast[np.abs(along_coast[:, 0] - 10) < 1]
    assert (middle[:, 1] > 1.0).all()  # the coastal route climbs towards the wall to keep it in view

    def share_seeing_two(path):
        return ((np.linalg.norm(path[:, None] - WALL[None], axis=-1) <= 5.0).sum(-1) >= 2).mean()

    assert share_seeing_two(along_coast) > 0.8 > 0.5 > share_seeing_two(straight)  # 0.87 along the coast here


def test_planner_reaches_the_goal_with_the_true_pose_on_open_maps():
    cfg = load_config(["agent=coastal_planner", "map=scatter", "arm=belief_stop"])
    env = make_env(cfg, num_envs=16, seed=3, device="cpu")
    from hydra.utils import instantiate

    records = run_episodes(env, instantiate(cfg.agent), seed=3, max_steps=cfg.env.max_steps)
    assert (records["outcome"] == OUTCOMES.index("success")).float().mean() >= 0.9


def test_an_enclosed_goal_is_an_outcome_of_its_own_not_a_crash(tmp_path):
    ring = [[10 + 3 * np.cos(a), 3 * np.sin(a)] for a in np.linspace(0, 2 * np.pi, 14, endpoint=False)]
    near = [[-2.0, 1.5], [-2.0, -1.5], [11.2, 0.0], [10.0, 1.2]]
    path = tmp_path / "enclosed.yaml"
    path.write_text(
        f"landmarks: {[list(map(float, p)) for p in ring + near]}\nstart: [0.0, 0.0, 0.0]\ngoal: [10.0, 0.0]\n"
    )
    cfg = load_config(["agent=shortest_planner", "map=file", f"map.path={path}", "env.start_clearance=0.5"])
    env = make_env(cfg, num_envs=2, seed=0, device="cpu")
    from hydra.utils import instantiate

    records = run_episodes(env, instantiate(cfg.agent), seed=0, max_steps=20)
    assert [OUTCOMES[i] for i in records["outcome"].tolist()] == ["no_path", "no_path"]


def test_planner_needs_its_env_and_is_refused_by_training():
    planner = CoastalPlanner()
    with pytest.raises(RuntimeError, match="bind"):
        planner(None)
    from failsafe_nav.config import ConfigError
    from failsafe_nav.training.trainer import Trainer

    with pytest.raises(ConfigError, match="oracle planner and needs no training"):
        Trainer(load_config(["agent=coastal_planner"]), "/nonexistent")


def test_planner_acts_on_the_belief_not_the_truth():
    cfg = load_config(["agent=coastal_planner", "map=scatter"])
    env = make_env(cfg, num_envs=4, seed=1, device="cpu")
    from hydra.utils import instantiate

    planner = instantiate(cfg.agent)
    planner.bind(env)
    td = env.reset()
    first = planner(td.clone())["action"]
    shifted = td.clone()
    shifted["pose_estimate"] = td["pose_estimate"] + torch.tensor([0.0, 0.0, 2.5])  # a belief facing elsewhere
    assert (planner(shifted)["action"] != first).any()


@pytest.mark.slow
def test_spread_at_goal_records_how_wide_the_belief_was_where_the_robot_truly_arrived():
    from hydra.utils import instantiate

    from failsafe_nav.evaluation.episodes import summarise

    spreads = {}
    for localiser in ("ground_truth", "dead_reckoning"):
        cfg = load_config(["agent=coastal_planner", "map=scatter", "arm=belief_stop", f"localiser={localiser}"])
        env = make_env(cfg, num_envs=16, seed=3, device="cpu")
        records = run_episodes(env, instantiate(cfg.agent), seed=3, max_steps=cfg.env.max_steps)
        success = records["outcome"] == OUTCOMES.index("success")
        assert not torch.isnan(records["spread_at_goal"][success]).any()  # a success was truly at the goal
        spreads[localiser] = summarise(records)
    assert spreads["ground_truth"]["spread_at_goal_median"] == 0.0  # the truth has no spread
    assert spreads["dead_reckoning"]["spread_at_goal_median"] > 0.05
    assert 0 < spreads["dead_reckoning"]["truly_at_goal_fraction"] <= 1
    never = run_episodes(env, instantiate(cfg.agent), seed=3, max_steps=2)  # two steps: nobody gets there
    assert torch.isnan(never["spread_at_goal"]).all() and summarise(never)["spread_at_goal_median"] is None
