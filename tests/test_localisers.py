import torch

from failsafe_nav import load_config, make_env


def _drive(env, steps, seed=0):
    gen = torch.Generator().manual_seed(seed)
    td = env.reset()
    out = []
    for _ in range(steps):
        td.set("action", torch.randint(1, 4, (env.batch_size[0],), generator=gen))
        td = env.step(td)["next"]
        out.append(td.select("pose", "pose_estimate", "done").clone())
    return torch.stack(out, 1)


def test_ground_truth_copies_the_true_pose():
    env = make_env(load_config(["localiser=ground_truth"]), num_envs=4)
    traj = _drive(env, 10)
    torch.testing.assert_close(traj["pose_estimate"], traj["pose"], atol=0, rtol=0)


def test_dead_reckoning_drifts_with_execution_noise():
    cfg = load_config(
        [
            "localiser=dead_reckoning",
            "env.motion_noise.v_std=0.1",
            "env.motion_noise.w_std=0.1",
            "map=file",
            "map.path=open_field",
        ]
    )
    env = make_env(cfg, num_envs=64, seed=0)
    traj = _drive(env, 40)
    error = (traj["pose_estimate"][..., :2] - traj["pose"][..., :2]).norm(dim=-1)
    assert float(error[:, 0].mean()) < 0.05
    assert float(error[:, -1].mean()) > 3 * float(error[:, 5].mean()) > 0


def test_dead_reckoning_partial_reset_restarts_only_flagged_rows():
    cfg = load_config(["localiser=dead_reckoning"])
    env = make_env(cfg, num_envs=4, seed=0)
    td = env.reset()
    for _ in range(3):
        td = env.step(td.set("action", torch.full((4,), 3)))["next"]
    before = env.transform[0].estimate.clone()
    td.set("_reset", torch.tensor([[False], [True], [False], [False]]))
    out = env.reset(td)
    after = env.transform[0].estimate
    torch.testing.assert_close(after[[0, 2, 3]], before[[0, 2, 3]], atol=0, rtol=0)
    torch.testing.assert_close(after[1], out["pose"][1], atol=0, rtol=0)


def test_false_goals_end_truly_outside_the_tolerance_and_successes_inside():
    from failsafe_nav.evaluation import OUTCOMES, evaluate_policy
    from failsafe_nav.testing.scripted import GoalSeekingPolicy

    cfg = load_config(["localiser=dead_reckoning", "env.motion_noise.w_std=0.2", "map=scatter"])
    env = make_env(cfg, num_envs=64, seed=0)
    summary, records = evaluate_policy(
        env, GoalSeekingPolicy(cfg.env.angular_velocities, cfg.env.dt), 3, cfg.env.max_steps
    )
    gap, outcome = records["final_goal_distance"], records["outcome"]
    success, false_goal = outcome == OUTCOMES.index("success"), outcome == OUTCOMES.index("false_goal")
    assert success.sum() >= 3 and false_goal.sum() >= 3
    assert (gap[success] < cfg.reward.goal_tolerance).all() and (gap[false_goal] >= cfg.reward.goal_tolerance).all()
    assert summary["false_goal_distance_mean"] == float(gap[false_goal].mean())


def test_a_localiser_that_keeps_the_base_contract_is_never_reset_to_the_truth_elsewhere():
    """A user's stateful localiser written to the documented interface (initialise, update,
    outputs; no allocate hook of its own): a reset of one env leaves the others' beliefs alone."""
    from failsafe_nav.localisation.base import Localiser
    from failsafe_nav.sim.kinematics import unicycle_step

    class OdometryOnly(Localiser):
        def initialise(self, rows, start_pose, tensordict):
            if not hasattr(self, "estimate") or len(self.estimate) != tensordict.batch_size[0]:
                self.estimate = torch.zeros(tensordict.batch_size[0], 3)
            self.estimate[rows] = start_pose

        def update(self, tensordict):
            odometry = tensordict.get("odometry")
            self.estimate = unicycle_step(self.estimate, odometry[:, 0], odometry[:, 1], 0.25)

        def outputs(self, tensordict):
            return {"pose_estimate": self.estimate.clone(), "pose_covariance": torch.zeros(len(self.estimate), 3, 3)}

    from torchrl.envs import Compose, TransformedEnv

    from failsafe_nav.pipeline import make_env

    cfg = load_config(["env.motion_noise.w_std=0.3"])
    base = make_env(cfg, num_envs=4, seed=0)
    env = TransformedEnv(base.base_env, Compose(OdometryOnly(), *[t.clone() for t in list(base.transform)[1:]]))
    td = env.reset()
    for _ in range(5):
        td = env.step(td.set("action", torch.full((4,), 3)))["next"]
    before = env.transform[0].estimate.clone()
    assert (before - td["pose"]).abs().max() > 1e-3  # drifted from the truth
    td.set("_reset", torch.tensor([[False], [True], [False], [False]]))
    out = env.reset(td)
    after = env.transform[0].estimate
    torch.testing.assert_close(after[[0, 2, 3]], before[[0, 2, 3]], atol=0, rtol=0)
    torch.testing.assert_close(after[1], out["pose"][1], atol=0, rtol=0)
