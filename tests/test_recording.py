import numpy as np
import torch
from rerun.chunk import RrdReader
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from failsafe_nav import load_config, make_env
from failsafe_nav.evaluation import OUTCOMES, evaluate_policy
from failsafe_nav.evaluation.outcomes import outcome_names
from failsafe_nav.pipeline import seed_env
from failsafe_nav.recording import RerunRecorder
from failsafe_nav.recording.trace import EpisodeTrace, load_trace_episode
from failsafe_nav.testing.scripted import GoalSeekingPolicy


def read_column(path, entity: str, component: str) -> tuple[np.ndarray, list]:
    """Steps and values of one component logged on the ``step`` timeline."""
    steps, values = [], []
    for chunk in RrdReader(str(path)).store().stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        steps += batch.column("step").to_pylist()
        values += batch.column(component).to_pylist()
    order = np.argsort(steps, kind="stable")  # entries of one step keep their logged order
    return np.asarray(steps)[order], [values[i] for i in order]


def rollout_poses(env, policy, seed: int, max_steps: int, row: int) -> tuple[np.ndarray, np.ndarray]:
    """True and estimated poses of one row's episode, stepped by hand (no trace involved)."""
    seed_env(env, seed)
    td = env.reset()
    true, estimate = [td["pose"][row].clone()], [td["pose_estimate"][row].clone()]
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        for _ in range(max_steps):
            td = env.step(policy(td))
            true.append(td["next", "pose"][row].clone())
            estimate.append(td["next", "pose_estimate"][row].clone())
            if td["next", "done"][row]:
                break
            td = step_mdp(td)
    return torch.stack(true).numpy(), torch.stack(estimate).numpy()


def test_recording_holds_the_episode_the_env_produced(tmp_path):
    cfg = load_config(["localiser=particle_filter", "localiser.num_particles=20"])
    env = make_env(cfg, num_envs=6, seed=0)
    policy = GoalSeekingPolicy(cfg.env.angular_velocities, cfg.env.dt)
    trace = EpisodeTrace(3)
    _, records = evaluate_policy(env, policy, 11, cfg.env.max_steps, trace)
    paths = RerunRecorder(episodes=2).write(trace, outcome_names(records["outcome"]), tmp_path)
    assert [p.name for p in paths] == ["episode_000.rrd", "episode_001.rrd"]

    for row, path in enumerate(paths):
        true, estimate = rollout_poses(env, policy, 11, cfg.env.max_steps, row)
        assert len(true) == records["length"][row] + 1
        steps, logged_true = read_column(path, "/world/robot/true", "Points2D:positions")
        np.testing.assert_array_equal(steps, np.arange(len(true)))
        np.testing.assert_array_equal(np.array(logged_true)[:, 0], true[:, :2])
        _, logged_estimate = read_column(path, "/world/robot/estimate", "Points2D:positions")
        np.testing.assert_array_equal(np.array(logged_estimate)[:, 0], estimate[:, :2])
        assert np.abs(true[:, :2] - estimate[:, :2]).max() > 0  # the filter is not the truth
        _, paths_logged = read_column(path, "/world/path/estimate", "LineStrips2D:strips")
        np.testing.assert_array_equal(np.array(paths_logged[-1][0]), estimate[:, :2])
        _, particles = read_column(path, "/world/particles", "Points2D:positions")
        assert {len(p) for p in particles} == {20}
        _, texts = read_column(path, "/events", "TextLog:text")
        outcome = OUTCOMES[int(records["outcome"][row])]
        assert texts[-1][0].startswith(f"episode over after {len(true) - 1} steps")
        assert ("success" if outcome == "success" else f"failure ({outcome})") in texts[-1][0]

    readers = [RrdReader(str(p)) for p in paths]
    assert all(len(r.blueprints()) == 1 for r in readers)
    ids = {r.recordings()[0].recording_id for r in readers}
    assert len(ids) == 2


def test_trace_file_round_trips_one_episode(tmp_path):
    cfg = load_config(["localiser=dead_reckoning"])
    env = make_env(cfg, num_envs=4, seed=0)
    trace = EpisodeTrace(2)
    _, records = evaluate_policy(
        env, GoalSeekingPolicy(cfg.env.angular_velocities, cfg.env.dt), 5, cfg.env.max_steps, trace
    )
    trace.save(tmp_path / "trajectories.npz")
    episode = load_trace_episode(tmp_path / "trajectories.npz", 1)
    assert len(episode["pose"]) == records["length"][1] + 1
    assert episode["done"][-1] and not episode["done"][:-1].any()
    np.testing.assert_array_equal(episode["goal"], trace.static["goal"][1])
    assert "particles" not in episode  # dead reckoning keeps no cloud


def test_recording_draws_the_95_percent_ellipse_and_the_nees_series(tmp_path):
    cfg = load_config(["localiser=ekf_slam"])
    env = make_env(cfg, num_envs=4, seed=0)
    trace = EpisodeTrace(1)
    _, records = evaluate_policy(
        env, GoalSeekingPolicy(cfg.env.angular_velocities, cfg.env.dt), 5, cfg.env.max_steps, trace
    )
    (path,) = RerunRecorder(episodes=1).write(trace, outcome_names(records["outcome"]), tmp_path)
    episode = trace.episode(0)
    steps, ellipses = read_column(path, "/world/robot/estimate_95", "LineStrips2D:strips")
    np.testing.assert_array_equal(steps, np.arange(len(episode["pose"])))
    for t in (5, len(steps) - 1):
        outline = np.array(ellipses[t][0]) - episode["pose_estimate"][t, :2]
        inverse = np.linalg.inv(episode["pose_covariance"][t, :2, :2].astype(np.float64))
        np.testing.assert_allclose(np.einsum("ei,ij,ej->e", outline, inverse, outline), 5.991, rtol=1e-3)
    _, nees = read_column(path, "/metrics/consistency/position_nees", "Scalars:scalars")
    np.testing.assert_allclose(np.array(nees)[1:, 0], episode["position_nees"][1:], rtol=1e-6)
    _, bound = read_column(path, "/metrics/consistency/bound_95", "Scalars:scalars")
    assert {round(b[0], 3) for b in bound} == {5.991}
    # the map's quality, step by step and at the end, agrees with the evaluation's record
    _, mapped = read_column(path, "/metrics/map/landmarks_mapped", "Scalars:scalars")
    assert mapped[0][0] == 0 and mapped[-1][0] == records["landmarks_mapped"][0] > 0
    _, texts = read_column(path, "/events", "TextLog:text")
    final = f"map: {records['landmarks_mapped'][0]:.0f} landmarks mapped of {records['landmarks_seen_enough'][0]:.0f}"
    assert texts[-2][0].startswith(final) and texts[-1][0].startswith("episode over")


def test_the_effective_sample_size_panel_is_there_only_with_particles():
    from failsafe_nav.recording.blueprint import default_blueprint

    def panel_origins(particles):
        _, column = default_blueprint(particles).root_container.contents
        return [str(view.origin) for view in column.contents]

    assert "/metrics/filter" in panel_origins(True)
    assert panel_origins(False) == [o for o in panel_origins(True) if o != "/metrics/filter"]
