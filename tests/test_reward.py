import pytest
import torch
from tensordict import TensorDict

from failsafe_nav.transforms.reward import FailsafeReward


def _step(reward, visible, collision, previous, distance, true_gap):
    b = len(visible)
    slots = torch.zeros(b, 4, dtype=torch.bool)
    for i, n in enumerate(visible):
        slots[i, :n] = True
    now = TensorDict({"goal_distance": torch.tensor(previous)[:, None]}, [b])
    pose = torch.zeros(b, 3)
    goal = torch.stack([torch.tensor(true_gap), torch.zeros(b)], -1)
    nxt = TensorDict(
        {
            "landmark_visible": slots,
            "collision": torch.tensor(collision)[:, None],
            "goal_distance": torch.tensor(distance)[:, None],
            "pose": pose,
            "goal": goal,
            "terminated": torch.zeros(b, 1, dtype=torch.bool),
            "done": torch.zeros(b, 1, dtype=torch.bool),
        },
        [b],
    )
    return reward._step(now, nxt)


def test_each_branch_and_the_papers_precedence():
    reward = FailsafeReward()
    out = _step(
        reward,
        visible=[1, 3, 3, 3, 1, 1, 3],
        collision=[False, True, False, False, True, False, True],
        previous=[5.0, 5.0, 0.7, 5.0, 5.0, 0.6, 0.6],
        distance=[4.75, 4.75, 0.3, 4.75, 4.75, 0.3, 0.3],
        true_gap=[4.75, 4.75, 0.3, 4.75, 4.75, 0.3, 0.3],
    )
    assert out["reward"][:, 0].tolist() == [-300.0, -300.0, 600.0, 2.5, -300.0, -300.0, -300.0]
    assert out["lost"][:, 0].tolist() == [True, False, False, False, True, True, False]
    assert out["terminated"][:, 0].tolist() == [True, True, True, False, True, True, True]
    assert out["reward"].shape == (7, 1)
    # lost beats collision and goal; collision beats goal
    lost_vs_goal = _step(FailsafeReward(r_lost=-1.0, r_collision=-2.0), [0], [False], [0.6], [0.3], [0.3])
    assert lost_vs_goal["reward"].item() == -1.0
    collision_vs_goal = _step(FailsafeReward(r_lost=-1.0, r_collision=-2.0), [3], [True], [0.6], [0.3], [0.3])
    assert collision_vs_goal["reward"].item() == -2.0


def test_baseline_neither_penalises_nor_ends_on_lost():
    reward = FailsafeReward(penalise_lost=False, terminate_on_lost=False)
    out = _step(reward, [0], [False], [5.0], [4.8], [4.8])
    assert abs(out["reward"].item() - 2.0) < 1e-5
    assert out["lost"].item() and not out["terminated"].item() and not out["done"].item()


def test_lost_penalised_but_not_terminal_when_configured():
    out = _step(FailsafeReward(terminate_on_lost=False), [1], [False], [5.0], [4.8], [4.8])
    assert out["reward"].item() == -300.0 and not out["done"].item()


def test_success_needs_the_true_distance_not_the_belief():
    reward = FailsafeReward(goal_tolerance=0.5)
    # believed 0.3 m from the goal, truly 2.0 m (biased estimate) vs truly 0.2 m
    out = _step(reward, [3, 3], [False, False], [0.8, 0.8], [0.3, 0.3], [2.0, 0.2])
    assert out["reached_goal"][:, 0].tolist() == [True, True]
    assert out["done"][:, 0].tolist() == [True, True]
    assert out["success"][:, 0].tolist() == [False, True]
    assert out["reward"][:, 0].tolist() == [600.0, 600.0]


def _belief_step(
    reward,
    sigma_before,
    sigma_after,
    distance,
    previous=None,
    collision=None,
    visible=3,
    true_gap=None,
    correlation=0.0,
):
    """Rows with isotropic-ish position beliefs of largest std ``sigma_after`` (m)."""
    b = len(sigma_after)

    def covariance(sigmas):
        cov = torch.zeros(b, 3, 3)
        s = torch.tensor(sigmas)
        cov[:, 0, 0], cov[:, 1, 1] = s.square(), (0.5 * s).square()
        cov[:, 0, 1] = cov[:, 1, 0] = correlation * s * 0.5 * s
        return cov

    now = TensorDict(
        {
            "goal_distance": torch.tensor(previous or [d + 0.25 for d in distance])[:, None],
            "pose_covariance": covariance(sigma_before),
        },
        [b],
    )
    nxt = TensorDict(
        {
            "landmark_visible": torch.arange(4)[None, :].expand(b, 4) < visible,
            "collision": torch.tensor(collision or [False] * b)[:, None],
            "goal_distance": torch.tensor(distance)[:, None],
            "pose": torch.zeros(b, 3),
            "goal": torch.stack([torch.tensor(true_gap or distance), torch.zeros(b)], -1),
            # the believed position: `distance` short of the goal along x (the belief's major axis)
            "pose_estimate": torch.stack(
                [torch.tensor(true_gap or distance) - torch.tensor(distance), torch.zeros(b), torch.zeros(b)], -1
            ),
            "pose_covariance": covariance(sigma_after),
            "terminated": torch.zeros(b, 1, dtype=torch.bool),
            "done": torch.zeros(b, 1, dtype=torch.bool),
        },
        [b],
    )
    return reward._step(now, nxt)


def test_belief_reward_cases_in_the_papers_order_with_lost_from_the_belief():
    from failsafe_nav.transforms import BeliefReward

    reward = BeliefReward(max_position_std=0.3, uncertainty_factor=0.0)
    out = _belief_step(
        reward,
        sigma_before=[0.1] * 5,
        sigma_after=[0.35, 0.35, 0.1, 0.1, 0.1],
        distance=[4.0, 0.3, 0.3, 4.0, 4.0],
        collision=[False, True, False, True, False],
        visible=0,  # no landmark in view at all: the count no longer decides
    )
    assert out["lost"][:, 0].tolist() == [True, True, False, False, False]
    # lost > collision > goal > progress (10 * 0.25 m)
    assert out["reward"][:, 0].tolist() == [-300.0, -300.0, 600.0, -300.0, 2.5]
    assert out["terminated"][:, 0].tolist() == [True, True, True, True, False]
    # with zero covariance (ground truth) lost never fires and the paper's reward is left
    exact = _belief_step(reward, [0.0, 0.0], [0.0, 0.0], [0.3, 4.0], visible=0)
    assert exact["lost"][:, 0].tolist() == [False, False] and exact["reward"][:, 0].tolist() == [600.0, 2.5]


def test_belief_reward_shapes_by_the_shrinking_spread():
    from failsafe_nav.transforms import BeliefReward

    out = _belief_step(
        BeliefReward(uncertainty_factor=100.0), sigma_before=[0.2, 0.1], sigma_after=[0.1, 0.2], distance=[4.0, 4.0]
    )
    torch.testing.assert_close(out["reward"][:, 0], torch.tensor([2.5 + 10.0, 2.5 - 10.0]))


def test_goal_confidence_is_a_conservative_bound_checked_by_monte_carlo():
    from failsafe_nav.transforms import confident_tolerance

    gen = torch.Generator().manual_seed(0)
    tolerance, confidence = 0.5, 0.8
    cases = torch.tensor([[0.05, 0.0], [0.10, 0.3], [0.15, 0.0], [0.20, 0.5], [0.08, 0.8], [0.12, 0.1]])  # (sigma, rho)
    for sigma, rho in cases.tolist():
        cov = torch.tensor([[sigma**2, rho * sigma * 0.6 * sigma], [rho * sigma * 0.6 * sigma, (0.6 * sigma) ** 2]])
        largest = float(torch.linalg.eigvalsh(cov).max().sqrt())
        limit = float(confident_tolerance(tolerance, confidence, torch.tensor([[largest]])))
        for distance in (0.02, 0.5 * max(limit, 0.0), max(limit - 1e-3, 0.0), limit + 0.05):
            draws = torch.randn(200_000, 2, generator=gen) @ torch.linalg.cholesky(cov).T
            believed = torch.tensor([distance, 0.0])
            # the goal sits at `distance` from the believed position; the truth is believed + error
            inside = float(((believed + draws).norm(dim=-1) < tolerance).float().mean())
            if distance < limit:
                assert inside >= confidence - 0.005, (sigma, rho, distance, inside)
    # exact for an isotropic belief centred on the goal: P = 1 - exp(-tol^2 / (2 sigma^2))
    sigma = tolerance / (2 * -torch.log(torch.tensor(1 - confidence))) ** 0.5
    assert float(confident_tolerance(tolerance, confidence, sigma.view(1, 1))) == pytest.approx(0.0, abs=1e-6)
    assert float(confident_tolerance(tolerance, 0.0, torch.tensor([[0.3]]))) == tolerance


def test_goal_confidence_in_the_reward_and_its_reduction_to_the_papers_test():
    for test in ("exact", "bound"):
        reward = FailsafeReward(goal_confidence=0.9, arrival_test=test)
        out = _belief_step(reward, [0.1] * 3, [0.1, 0.0, 0.1], distance=[0.4, 0.4, 0.2])
        # bound: 0.5 - 2.146 * 0.1 = 0.285 m; exact: P = 0.84 at 0.4 m (one std inside the edge along the
        # major axis), 1.0 at 0.2 m: 0.4 m is not sure enough, 0.2 m is; zero spread is the paper's test
        assert out["reached_goal"][:, 0].tolist() == [False, True, True], test
        assert out["reward"][:, 0].tolist()[1:] == [600.0, 600.0]


def test_the_exact_test_accepts_what_the_belief_says_and_the_bound_does_not():
    """Issue 25's numbers: an isotropic belief of std 0.36 m at confidence 0.5 gives P >= 0.5 at every
    believed distance below 0.30 m, while the bound accepts only d < 0.5 - 0.36 * 1.177 = 0.076 m."""
    from failsafe_nav.transforms import arrival_probability

    def arrives(test, distance, sigma=0.36, confidence=0.5):
        reward = FailsafeReward(goal_confidence=confidence, arrival_test=test)
        b = len(distance)
        goal = torch.zeros(b, 2)
        td = TensorDict(
            {
                "goal_distance": torch.tensor(distance)[:, None],
                "goal": goal,
                "pose_estimate": torch.stack([torch.tensor(distance), torch.zeros(b), torch.zeros(b)], -1),
                "pose_covariance": torch.diag(torch.tensor([sigma**2, sigma**2, 0.01])).expand(b, 3, 3),
            },
            [b],
        )
        return reward.has_arrived(td)[:, 0].tolist()

    assert arrives("bound", [0.07, 0.08, 0.2, 0.29]) == [True, False, False, False]
    assert arrives("exact", [0.07, 0.08, 0.2, 0.29, 0.31, 0.6]) == [True, True, True, True, False, False]
    # the exact crossing of P = 0.5 for sigma 0.36 m lies between 0.29 and 0.31 m
    p = arrival_probability(torch.tensor([[0.29, 0.0], [0.31, 0.0]]), torch.eye(2).expand(2, 2, 2) * 0.36**2, 0.5)
    assert p[0] > 0.5 > p[1]
    # a low confidence never accepts a believed distance beyond the tolerance, a zero confidence is the paper's
    assert arrives("exact", [0.49, 0.51], sigma=2.0, confidence=0.01) == [True, False]
    assert arrives("exact", [0.49, 0.51], sigma=2.0, confidence=0.0) == [True, False]


def test_a_covariance_that_is_not_positive_semidefinite_never_declares():
    reward = FailsafeReward(goal_confidence=0.3)
    td = TensorDict(
        {
            "goal_distance": torch.tensor([[0.1], [0.1]]),
            "goal": torch.zeros(2, 2),
            "pose_estimate": torch.tensor([[0.1, 0.0, 0.0], [0.1, 0.0, 0.0]]),
            "pose_covariance": torch.stack([torch.diag(torch.tensor([0.01, -0.01, 0.0])), torch.eye(3) * 0.01]),
        },
        [2],
    )
    assert reward.has_arrived(td)[:, 0].tolist() == [False, True]


def test_unknown_arrival_test_fails_in_one_line():
    with pytest.raises(ValueError, match="^arrival_test='chi2' is not allowed: expected one of exact, bound$"):
        FailsafeReward(arrival_test="chi2")


def test_success_is_only_a_declared_arrival_inside_the_radius():
    """An orbiting robot truncated inside the radius is a timeout; a collision inside it is a collision;
    a terminal lost inside it is lost; a declared arrival outside is a false goal."""
    from failsafe_nav.evaluation import OUTCOMES, classify

    reward = FailsafeReward(goal_tolerance=0.5)
    b = 4
    now = TensorDict({"goal_distance": torch.full((b, 1), 0.9)}, [b])
    nxt = TensorDict(
        {
            "landmark_visible": torch.tensor([[True] * 4, [True] * 4, [False] * 4, [True] * 4]),
            "collision": torch.tensor([[False], [True], [False], [False]]),
            # believed: rows 0-2 outside the radius (no declaration), row 3 inside
            "goal_distance": torch.tensor([[0.7], [0.7], [0.7], [0.3]]),
            "pose": torch.zeros(b, 3),
            # truly: rows 0-2 inside, row 3 outside
            "goal": torch.tensor([[0.2, 0.0], [0.2, 0.0], [0.2, 0.0], [1.5, 0.0]]),
            "terminated": torch.zeros(b, 1, dtype=torch.bool),
            "done": torch.tensor([[True], [False], [False], [False]]),  # row 0: the StepCounter's truncation
        },
        [b],
    )
    out = reward._step(now, nxt)
    assert out["success"][:, 0].tolist() == [False, False, False, False]
    assert [OUTCOMES[i] for i in classify(out).tolist()] == ["timeout", "collision", "lost", "false_goal"]


@pytest.mark.parametrize(
    "kwargs, match", [({"goal_confidence": 1.0}, "goal_confidence"), ({"goal_confidence": -0.1}, "goal_confidence")]
)
def test_bad_goal_confidence_fails(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FailsafeReward(**kwargs)


def _cause_names(out):
    from failsafe_nav.transforms import TERMINATION_CAUSES

    return [TERMINATION_CAUSES[i] for i in out["termination"][:, 0].tolist()]


def test_termination_cause_follows_the_case_order_of_every_reward():
    from failsafe_nav.transforms import BeliefReward

    # rows: lost+collision+goal, collision+goal, goal, progress, lost only, lost+goal
    visible, collision = [1, 3, 3, 3, 1, 1], [True, True, False, False, False, False]
    previous, distance = [0.6, 0.6, 0.6, 5.0, 5.0, 0.6], [0.3, 0.3, 0.3, 4.8, 4.8, 0.3]
    paper = _step(FailsafeReward(), visible, collision, previous, distance, distance)
    assert _cause_names(paper) == ["lost", "collision", "goal_believed", "running", "lost", "lost"]
    baseline_reward = FailsafeReward(penalise_lost=False, terminate_on_lost=False)
    baseline = _step(baseline_reward, visible, collision, previous, distance, distance)
    assert _cause_names(baseline) == ["collision", "collision", "goal_believed", "running", "running", "goal_believed"]
    penalised_only = _step(FailsafeReward(terminate_on_lost=False), visible, collision, previous, distance, distance)
    assert _cause_names(penalised_only) == _cause_names(baseline)
    belief = _belief_step(
        BeliefReward(max_position_std=0.3),
        sigma_before=[0.1] * 4,
        sigma_after=[0.35, 0.1, 0.1, 0.35],
        distance=[0.3, 0.3, 4.0, 4.0],
        collision=[True, True, False, False],
    )
    assert _cause_names(belief) == ["lost", "collision", "running", "lost"]


def test_truncation_is_a_cause_of_its_own():
    reward = FailsafeReward()
    b = 2
    now = TensorDict({"goal_distance": torch.tensor([[5.0], [5.0]])}, [b])
    nxt = TensorDict(
        {
            "landmark_visible": torch.ones(b, 4, dtype=torch.bool),
            "collision": torch.zeros(b, 1, dtype=torch.bool),
            "goal_distance": torch.tensor([[4.8], [0.2]]),
            "pose": torch.zeros(b, 3),
            "goal": torch.tensor([[4.8, 0.0], [0.2, 0.0]]),
            "terminated": torch.zeros(b, 1, dtype=torch.bool),
            "done": torch.ones(b, 1, dtype=torch.bool),  # the StepCounter truncated both
        },
        [b],
    )
    out = reward._step(now, nxt)
    assert _cause_names(out) == ["truncated", "goal_believed"]


def test_believed_arrival_while_lost_is_a_false_goal_where_lost_is_not_terminal():
    """The miscount of issue 16: under belief_stop (lost off) an arrival with the lost flag set
    was counted lost. It is a false goal when truly away, a success when truly there."""
    from failsafe_nav.evaluation import OUTCOMES, classify
    from failsafe_nav.transforms import BeliefReward

    belief_stop = BeliefReward(max_position_std=0.3, goal_confidence=0.5, terminate_on_lost=False, penalise_lost=False)
    # largest std 0.1 m < 0.3 m would not be lost; use a wide belief and a small believed distance
    out = _belief_step(belief_stop, [0.35, 0.35], [0.35, 0.35], distance=[0.0, 0.0], true_gap=[2.0, 0.1])
    # believed at 0.0 m under a 0.35 m std: P = 0.82 >= 0.5, sure enough, and the belief is "lost" wide
    assert out["lost"][:, 0].tolist() == [True, True] and out["reached_goal"][:, 0].tolist() == [True, True]
    assert _cause_names(out) == ["goal_believed", "goal_believed"]
    assert [OUTCOMES[i] for i in classify(out).tolist()] == ["false_goal", "success"]
    # the same step under the paper's terminal lost case is lost
    paper = _belief_step(BeliefReward(max_position_std=0.3, goal_confidence=0.5), [0.35], [0.35], [0.0], true_gap=[2.0])
    assert [OUTCOMES[i] for i in classify(paper).tolist()] == ["lost"]


def test_spread_cost_charges_each_step_of_a_belief_wider_than_the_threshold():
    from failsafe_nav.transforms import BeliefReward

    reward = BeliefReward(max_position_std=1.0, spread_cost=10.0, spread_threshold=0.25)
    # largest std after the step: 0.1 (tight), 0.25 (at the threshold), 0.45 (0.2 m above it)
    out = _belief_step(reward, sigma_before=[0.1, 0.25, 0.45], sigma_after=[0.1, 0.25, 0.45], distance=[4.0] * 3)
    torch.testing.assert_close(out["reward"][:, 0], torch.tensor([2.5, 2.5, 2.5 - 10.0 * 0.2]))
    # terminal cases keep their fixed rewards: the cost only shapes the last case
    goal = _belief_step(reward, [0.45], [0.45], distance=[0.0], true_gap=[0.0])
    assert goal["reward"].item() == 600.0
    with pytest.raises(ValueError, match="spread_cost"):
        BeliefReward(spread_cost=-1.0)


def test_clearance_cost_charges_each_metre_inside_the_clearance_of_the_nearest_landmark_in_view():
    reward = FailsafeReward(min_landmarks=0, clearance_cost=10.0, clearance=2.0)
    assert "landmark_range" in reward.in_keys and "landmark_range" not in FailsafeReward().in_keys
    now = TensorDict({"goal_distance": torch.full((4, 1), 5.0)}, [4])
    # nearest reading in view: 1.5 m (0.5 inside), 3 m (outside), 1.2 m in view beside a 0.5 m one out of
    # view (0.8 inside), nothing in view
    ranges = torch.tensor([[1.5, 4.0], [3.0, 6.0], [1.2, 0.5], [0.3, 0.4]])
    visible = torch.tensor([[True, True], [True, False], [True, False], [False, False]])
    nxt = TensorDict(
        {
            "landmark_visible": visible,
            "landmark_range": ranges,
            "collision": torch.zeros(4, 1, dtype=torch.bool),
            "goal_distance": torch.full((4, 1), 4.75),
            "pose": torch.zeros(4, 3),
            "goal": torch.tensor([[5.0, 0.0]] * 4),
            "terminated": torch.zeros(4, 1, dtype=torch.bool),
            "done": torch.zeros(4, 1, dtype=torch.bool),
        },
        [4],
    )
    out = reward._step(now, nxt)
    torch.testing.assert_close(out["reward"][:, 0], torch.tensor([2.5 - 5.0, 2.5, 2.5 - 8.0, 2.5]))
    with pytest.raises(ValueError, match="clearance"):
        FailsafeReward(clearance=0.0)
