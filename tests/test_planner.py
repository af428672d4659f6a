"""The oracle planners: cost-to-go on the true map, followed from the believed pose."""

import numpy as np
import pytest
import torch

from failsafe_nav.agents.planner import CoastalPlanner, cost_to_go, grid_centres, landmark_cover, planned_blind_length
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
    never = run_episodes(env, instantiate(cfg.agent), seed=3, max_steps=2)  # two steps: nobody gets there
    assert torch.isnan(never["spread_at_goal"]).all() and summarise(never)["spread_at_goal_median"] is None


def test_planned_blind_length_follows_the_descent_of_the_field():
    goal = np.array([20.0, 0.0])
    field, blind = cost_to_go(WALL, BOUNDS, goal, 0.25, 1.4, 5.0, 2, blind_cost=0.0, with_blind=True)
    start = (32, 20)  # the cell of (0.125, 0.125)
    # the shortest path runs along y = 0, 6 m from the wall: blind all the way (the wall is 6 m off,
    # beyond the 5 m sensor range), so its blind length is its length, about 20 m
    assert planned_blind_length(field, blind, start, 0.25) == pytest.approx(field[start], abs=0.3)
    coastal, blind = cost_to_go(WALL, BOUNDS, goal, 0.25, 1.4, 5.0, 2, blind_cost=3.0, with_blind=True)
    # the coastal route climbs into view of the wall: blind only on the way up and down
    assert 0.5 < planned_blind_length(coastal, blind, start, 0.25) < 6.0
    assert np.isnan(planned_blind_length(coastal, blind, (0, 0), 0.25))  # no finite cost: no route


@pytest.mark.slow
@pytest.mark.parametrize(
    "agent, scene, least_planned",
    [
        ("coastal_planner", ["map=strait"], 2.0),  # a strait scene: its route must cross some open water
        ("coastal_planner", ["map=file", "map.path=crossing"], 0.0),  # the plan rides the range's edge
        ("shortest_planner", ["map=file", "map.path=crossing"], 4.5),  # 5 m of open water on the line
    ],
)
def test_the_follower_keeps_to_its_planned_route_under_the_true_pose(agent, scene, least_planned):
    """Issue 25: the robot under the true pose drives no more blind metres than its plan has (within
    10% or 0.5 m, on average over the episodes of a scene). On ``crossing`` the follower scoring its
    rollouts on the cell staircase drove 0.69 / 0.64 m more than planned (coastal / shortest, these
    episodes); on the interpolated field 0.03 / 0.26 m."""
    from hydra.utils import instantiate

    cfg = load_config([f"agent={agent}", *scene, "arm=belief_stop", "localiser=ground_truth"])
    env = make_env(cfg, num_envs=24, seed=54321, device="cpu")
    records = run_episodes(env, instantiate(cfg.agent), seed=54321, max_steps=cfg.env.max_steps)
    planned, driven = float(records["planned_blind_length"].mean()), float(records["blind_length"].mean())
    assert planned >= least_planned
    assert abs(driven - planned) <= max(0.1 * planned, 0.5), (planned, driven)
    assert (records["outcome"] == OUTCOMES.index("success")).all()


def test_the_follower_reads_the_cost_to_go_bilinearly_between_cell_centres():
    """A field linear in the cell indices is reproduced exactly between cell centres; next to a
    blocked cell the follower falls back to the cell's own value, and a blocked cell stays inf."""
    planner = CoastalPlanner(resolution=0.5)
    rows, cols = torch.meshgrid(torch.arange(6.0), torch.arange(8.0), indexing="ij")
    planner.field = (2.0 * rows + 3.0 * cols)[None]  # (1, H, W): value 2 per row (y), 3 per column (x)
    planner.field[0, 5, 7] = torch.inf
    planner.origin = torch.tensor([[-1.0, 2.0]])
    points = torch.tensor([[[0.1, 3.3], [-0.75, 2.25], [1.2, 4.05], [2.3, 4.6], [2.9, 4.9]]])
    value = planner.interpolated_cost_to_go(points)
    x, y = (points[0, :3, 0] + 1.0) / 0.5 - 0.5, (points[0, :3, 1] - 2.0) / 0.5 - 0.5  # cell-centre units
    torch.testing.assert_close(value[0, :3], 2.0 * y + 3.0 * x)
    assert value[0, 3] == planner.lookup(points)[0, 3] == 2.0 * 5 + 3.0 * 6  # its corners include the blocked cell
    assert torch.isinf(value[0, 4])  # in it


def test_the_belief_margin_never_blocks_the_goal():
    """A goal 2.19 m from a landmark (the crossing map's) under a 0.5 m belief: 2 sigma would grow the
    landmark over the goal; the margin is capped at the goal's own clearance and the robot drives on."""
    from types import SimpleNamespace

    landmarks = torch.tensor([[[10.0, 2.19], [0.0, 3.0], [5.0, 3.0]]])
    base = SimpleNamespace(
        num_envs=1,
        device=torch.device("cpu"),
        landmarks=landmarks,
        landmark_mask=torch.ones(1, 3, dtype=torch.bool),
        bounds=torch.tensor([[-5.0, -8.0, 15.0, 8.0]]),
        goal=torch.tensor([[10.0, 0.0]]),
        pose=torch.tensor([[8.8, 0.0, 0.0]]),
    )
    planner = CoastalPlanner(belief_margin=2.0)
    planner.bind(SimpleNamespace(base_env=base))
    from tensordict import TensorDict

    td = TensorDict(
        {"pose_estimate": torch.tensor([[8.8, 0.0, 0.0]]), "pose_covariance": torch.eye(3)[None] * 0.25}, [1]
    )
    action = int(planner(td)["action"])
    assert float(planner.margin_cap) == pytest.approx(2.19 - 1.4 - 0.25, abs=1e-5)
    assert action == 2  # straight on (w = 0) into the goal 1.2 m ahead, not a fallback swerve


def _wall_scene(start=(0.0, 0.0), goal=(20.0, 0.0)):
    from types import SimpleNamespace

    landmarks = torch.from_numpy(WALL).float()[None]
    base = SimpleNamespace(
        num_envs=1,
        device=torch.device("cpu"),
        landmarks=landmarks,
        landmark_mask=torch.ones(1, len(WALL), dtype=torch.bool),
        bounds=torch.from_numpy(BOUNDS).float()[None],
        goal=torch.tensor([goal]),
        pose=torch.tensor([[*start, 0.0]]),
    )
    return SimpleNamespace(base_env=base)


def test_the_belief_planner_predicts_a_tighter_belief_along_the_coast_and_takes_that_route():
    from failsafe_nav.agents.belief_planner import BeliefSpacePlanner
    from failsafe_nav.localisation import EKFSLAMLocaliser

    planner = BeliefSpacePlanner(EKFSLAMLocaliser(), candidate_blind_costs=[0.0, 3.0], both_sides=False)
    env = _wall_scene()
    planner.bind(env)
    rows = torch.tensor([0])
    candidates = []
    for blind_cost in (0.0, 3.0):
        from failsafe_nav.agents.belief_planner import route_poses
        from failsafe_nav.agents.planner import descend

        plan = planner.field_for(0, blind_cost)
        route = descend(plan[0], planner.start_cell(0))
        centres = BOUNDS[:2] + (np.array(route)[:, ::-1] + 0.5) * 0.25
        points = np.concatenate([[[0.0, 0.0]], centres, [[20.0, 0.0]]])
        candidates.append((0, blind_cost, plan, route_poses(points, 0.0, 0.25)))
    probability, spread = planner.predict(rows, candidates)
    # 20 m blind along y = 0 (dead reckoning only) against a route that keeps the wall in view
    assert spread[1] < 0.7 * spread[0] and probability[1] > probability[0]  # 0.80 m against 1.31 m here
    planner.plan(rows)
    assert float(planner.planned_spread[0]) == pytest.approx(float(spread[1]), rel=1e-5)
    assert 0.5 < float(planner.planned_blind_length[0]) < 6.0  # the coastal route was installed


def test_route_poses_are_evenly_spaced_along_the_route():
    from failsafe_nav.agents.belief_planner import route_poses

    poses = route_poses(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), start_heading=0.3, spacing=0.25)
    assert len(poses) == 9 and poses[0, 2] == 0.3
    steps = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=-1)
    np.testing.assert_allclose(steps[[0, 1, 2, 4, 5, 6, 7]], 0.25, atol=1e-9)
    assert poses[-1, 2] == pytest.approx(np.pi / 2)


def test_an_empty_candidate_set_fails_in_one_line_naming_the_key():
    from failsafe_nav.agents.belief_planner import BeliefSpacePlanner
    from failsafe_nav.config import ConfigError
    from failsafe_nav.localisation import EKFSLAMLocaliser

    with pytest.raises(ConfigError, match="agent.candidate_blind_costs") as err:
        load_config(["agent=belief_planner", "agent.candidate_blind_costs=[]"])
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match=r"^candidate_blind_costs=\[\] is not allowed: expected a non-empty list$"):
        BeliefSpacePlanner(EKFSLAMLocaliser(), candidate_blind_costs=[])


def test_landmark_cover_equals_the_full_distance_matrix():
    rng = np.random.default_rng(5)
    bounds = np.array([-5.0, -4.0, 31.0, 27.5])
    grid = grid_centres(bounds, 0.25)
    for count in (0, 1, 40):
        landmarks = rng.uniform(-8, 34, (count, 2))  # some outside the grid, whose discs reach in
        seen, near = landmark_cover(grid, bounds[:2], 0.25, landmarks, 5.0, 1.4)
        distance = np.linalg.norm(grid[:, :, None, :] - landmarks, axis=-1)  # (H, W, L)
        assert np.array_equal(seen, (distance <= 5.0).sum(-1)) and np.array_equal(near, (distance < 1.4).any(-1))
    assert seen.max() >= 3 and near.any() and not near.all()


def test_the_oracle_rows_read_the_field_bilinearly_and_the_teachers_as_measured():
    """The evaluation planners use the mended follower; the teachers keep the per-cell follower the
    teacher study measured (docs/teacher.md), unless told otherwise."""
    assert load_config(["agent=coastal_planner"]).agent.smooth_field is True
    for teacher in ("coastal_planner", "coastal_planner_advisor", "shortest_planner", "belief_planner"):
        assert load_config(["agent=dqn", f"teacher={teacher}"]).teacher.policy.smooth_field is False
    cfg = load_config(["agent=dqn", "teacher=coastal_planner", "teacher.policy.smooth_field=true"])
    assert cfg.teacher.policy.smooth_field is True
