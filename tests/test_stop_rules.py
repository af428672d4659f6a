"""Every stop rule from one rollout, and what an evaluation reports of them."""

import pytest
import torch
from hydra.utils import instantiate

from failsafe_nav.config import load_config
from failsafe_nav.evaluation import OUTCOMES, run_episodes
from failsafe_nav.evaluation.outcomes import outcome_rates
from failsafe_nav.evaluation.stop_rules import (
    operating_point,
    reliability,
    rule_names,
    score_stop_rules,
    summarise_stop_rules,
)
from failsafe_nav.pipeline import make_env
from failsafe_nav.reporting.aggregate import rechosen_operating_points
from failsafe_nav.transforms.reward import reward_of

EPISODES, SEED = 24, 7


def _real_run(confidence: float):
    cfg = load_config(
        [
            "agent=coastal_planner",
            "localiser=ekf_slam",
            "map=strait",
            "arm=belief_stop",
            f"reward.goal_confidence={confidence}",
        ]
    )
    env = make_env(cfg, num_envs=EPISODES, seed=SEED, device="cpu")
    return env, instantiate(cfg.agent), run_episodes(env, instantiate(cfg.agent), SEED, cfg.env.max_steps), cfg


@pytest.mark.slow
def test_one_rollout_scores_each_rule_as_a_real_run_at_that_rule_ends():
    confidences = [0.5, 0.9]
    env, policy, _, cfg = _real_run(0.5)
    scored = score_stop_rules(env, policy, SEED, cfg.env.max_steps, confidences)
    names = rule_names(confidences)
    assert names == ["plain", "c=0.5", "c=0.9"]
    for column, confidence in enumerate([0.0, *confidences]):
        _, _, real, _ = _real_run(confidence)
        assert scored["outcome"][:, column].tolist() == real["outcome"].tolist(), confidence
        declared = real["outcome"] == OUTCOMES.index("success")
        declared |= real["outcome"] == OUTCOMES.index("false_goal")
        assert (scored["declared_step"][:, column] > 0).tolist() == declared.tolist()
        assert (scored["declared_step"][declared, column].float() == real["length"][declared]).all()
        torch.testing.assert_close(
            scored["declared_probability"][declared, column], real["declared_probability"][declared]
        )
    # the rules differ here: the plain rule declares more often than c = 0.9 (this map, these episodes)
    assert (scored["declared_step"][:, 0] > 0).sum() > (scored["declared_step"][:, 2] > 0).sum()
    # the reward declares again after the scoring
    assert reward_of(env).declares_arrival
    # declarable bounds every rule: a success is a declarable episode, and some declarable ones are lost
    success = scored["outcome"] == OUTCOMES.index("success")
    assert (success <= scored["declarable"]).all()
    assert (scored["declarable"] & ~success).any(), "the bound is reached everywhere: the test shows nothing"
    summary = summarise_stop_rules(scored, 0.5, None, [0.1])
    for name, rule in summary["rules"].items():
        assert rule["success_rate"] <= rule["declarable_rate"], name
        # the rule's own declarations only: as many as its declared episodes
        assert rule["reliability"]["declarations"] == int((scored["declared_step"][:, names.index(name)] > 0).sum())


def _scored(outcomes, probabilities, confidences, gaps=None):
    outcome = torch.tensor([[OUTCOMES.index(o) for o in row] for row in outcomes])
    return {
        "outcome": outcome,
        "declared_probability": torch.tensor(probabilities, dtype=torch.float32),
        "declared_step": torch.ones_like(outcome),
        "declarable": outcome != OUTCOMES.index("false_goal"),  # every other episode was declarable here
        "closest_believed_approach_gap": torch.tensor(gaps if gaps is not None else [0.1] * len(outcomes)),
        "non_psd_declarations": torch.zeros(len(outcomes), dtype=torch.long),
        "confidences": torch.tensor([0.0, *confidences]),
    }


@pytest.mark.slow
def test_a_finer_grid_rechosen_on_fewer_confidences_gives_that_grids_own_points():
    env, policy, _, cfg = _real_run(0.5)
    validation_env = make_env(cfg, num_envs=EPISODES, seed=SEED + 1, device="cpu")

    def section(confidences):
        held_out = score_stop_rules(env, policy, SEED, cfg.env.max_steps, confidences)
        validation = score_stop_rules(validation_env, policy, SEED + 1, cfg.env.max_steps, confidences)
        return summarise_stop_rules(held_out, 0.5, validation, [0.05, 0.1, 0.3])

    fine, coarse = section([0.5, 0.6, 0.7, 0.8, 0.9]), section([0.5, 0.9])
    assert {name: fine["rules"][name] for name in coarse["rules"]} == coarse["rules"]
    assert rechosen_operating_points(fine, [0.5, 0.9], [0.05, 0.1, 0.3]) == coarse["operating_points"]
    # the finer grid chose another rule for some budget here, or the test shows nothing
    assert [p["rule"] for p in fine["operating_points"]] != [p["rule"] for p in coarse["operating_points"]]


def test_operating_points_are_chosen_on_validation_and_reported_on_held_out_episodes():
    nan = float("nan")
    # 4 episodes, rules plain / c=0.5 / c=0.9
    held_out = _scored(
        [
            ["success", "success", "timeout"],
            ["false_goal", "false_goal", "timeout"],
            ["false_goal", "success", "success"],
            ["success", "success", "success"],
        ],
        [[0.4, 0.6, nan], [0.3, 0.55, nan], [0.2, 0.7, 0.95], [0.9, 0.9, 0.92]],
        [0.5, 0.9],
        gaps=[0.1, 0.8, 0.2, 0.3],
    )
    validation = _scored(
        [["success", "success", "success"], ["false_goal", "success", "timeout"]] * 2,
        [[0.6, 0.6, 0.95], [0.2, 0.6, nan]] * 2,
        [0.5, 0.9],
    )
    summary = summarise_stop_rules(held_out, 0.5, validation, [0.05, 0.5])
    assert summary["rules"]["plain"]["success_rate"] == 0.5 and summary["rules"]["c=0.5"]["false_goal_rate"] == 0.25
    tight, loose = summary["operating_points"]
    # validation: c=0.5 has 100% success and no false goals: chosen for both budgets; reported on held-out
    assert tight["rule"] == loose["rule"] == "c=0.5" and tight["chosen_on"] == "validation"
    assert tight["success_rate"] == 0.75 and tight["false_goal_rate"] == 0.25
    assert summary["closest_believed_approach_inside"] == 0.75  # three of four closest approaches truly inside
    # each rule's own declarations: c=0.9 declared twice (0.95, 0.92), both successes
    strict = summary["rules"]["c=0.9"]
    # no c=0.9 episode was a false goal, so in this fixture every one was declarable
    assert strict["reliability"]["declarations"] == 2 and strict["declarable_rate"] == 1.0
    assert strict["calibration_error"] == pytest.approx(1 - (0.95 + 0.92) / 2)
    assert tight["declarable_rate"] == summary["rules"]["c=0.5"]["declarable_rate"] == 0.75
    assert tight["calibration_error"] == summary["rules"]["c=0.5"]["calibration_error"]
    # the validation rules are kept: the stored points come back, and another grid is chosen after the fact
    kept = summary["validation_rules"]["c=0.5"]
    rates = outcome_rates(validation["outcome"][:, 1], ("success", "false_goal"))
    assert {key: kept[key] for key in rates} == rates
    assert kept["confidence"] == 0.5 and kept["declarable_rate"] == 1.0
    assert rechosen_operating_points(summary, budgets=[0.05, 0.5]) == summary["operating_points"]
    tight_09, loose_09 = rechosen_operating_points(summary, [0.9], budgets=[0.05, 0.5])
    # without c=0.5: c=0.9 (validation: 50% success, no false goals) for both, the plain rule's tie
    # (50% at 50% false goals) losing on false goals; reported on held-out: 2 of 4
    assert tight_09["rule"] == loose_09["rule"] == "c=0.9" and tight_09["success_rate"] == 0.5
    assert rechosen_operating_points({"rules": summary["rules"]}, [0.9], [0.05])[0]["chosen_on"] == "held_out"
    with pytest.raises(ValueError, match=r"holds no rule c=0.7 \(it has plain, c=0.5, c=0.9\)"):
        rechosen_operating_points(summary, [0.7])
    # without validation episodes the held-out ones choose, and say so; a budget nobody meets gives None
    alone = operating_point(summary["rules"], None, 0.0)
    assert alone["rule"] == "c=0.9" and alone["chosen_on"] == "held_out" and alone["success_rate"] == 0.5
    empty = operating_point({"plain": {"false_goal_rate": 0.5, "success_rate": 0.5, "confidence": 0.0}}, None, 0.1)
    assert empty["rule"] is None


def test_a_no_path_episode_is_no_declaration_and_not_declarable():
    from failsafe_nav.evaluation.stop_rules import rules_of

    scored = _scored([["no_path", "no_path"], ["success", "success"]], [[float("nan")] * 2, [0.9, 0.9]], [0.5])
    scored["declarable"][0] = False  # as score_stop_rules writes a no_path row
    rule = rules_of(scored)["c=0.5"]
    assert rule["reliability"]["declarations"] == 1 and rule["declarable_rate"] == 0.5
    assert rule["no_path_rate"] == 0.5 and rule["success_rate"] == 0.5


def test_the_reward_and_the_scoring_share_one_stop_rule():
    from tensordict import TensorDict

    from failsafe_nav.transforms import FailsafeReward, StopRule

    # believed distances 0.1 / 0.4 / 0.6 m; beliefs 0.05 m wide and one 0.4 m wide
    td = TensorDict(
        {
            "goal_distance": torch.tensor([[0.1], [0.4], [0.1]]),
            "pose_estimate": torch.tensor([[0.1, 0.0, 0.0], [0.4, 0.0, 0.0], [0.1, 0.0, 0.0]]),
            "goal": torch.zeros(3, 2),
            "pose_covariance": torch.diag_embed(
                torch.tensor([[0.05, 0.05, 0.0], [0.05, 0.05, 0.0], [0.4, 0.4, 0.0]]) ** 2
            ),
        },
        batch_size=[3],
    )
    confidences = torch.tensor([0.0, 0.5, 0.9])
    for test in ("exact", "bound"):
        at, _ = StopRule(0.5, 0.5, test).passes_at(td, confidences)
        for column, confidence in enumerate(confidences.tolist()):
            reward = FailsafeReward(goal_confidence=confidence, arrival_test=test)
            assert at[:, column].tolist() == reward.has_arrived(td)[:, 0].tolist(), (test, confidence)
    # the plain rule reads no belief; 0.9 refuses the wide belief and the one near the edge
    assert at[:, 0].tolist() == [True, True, True] and at[:, 2].tolist() == [True, False, False]
    with pytest.raises(ValueError, match="^a stop confidence must be in \\[0, 1\\), got 1$"):
        StopRule(0.5, 1.0)


def test_reliability_bins_and_expected_calibration_error():
    probability = torch.tensor([0.05, 0.15, 0.15, 0.95, 0.95, 0.95, 0.95, float("nan")])
    success = torch.tensor([False, True, False, True, True, True, False, True])
    out = reliability(probability, success, bins=10)
    assert out["declarations"] == 7 and out["count"][0] == 1 and out["count"][1] == 2 and out["count"][9] == 4
    assert out["success_rate"][9] == 0.75 and out["mean_probability"][1] == pytest.approx(0.15)
    # ECE = (1 |0 - 0.05| + 2 |0.5 - 0.15| + 4 |0.75 - 0.95|) / 7
    assert out["expected_calibration_error"] == pytest.approx((0.05 + 0.7 + 0.8) / 7)
    assert reliability(torch.tensor([float("nan")]), torch.tensor([True]))["expected_calibration_error"] is None


@pytest.mark.parametrize(
    "override, key",
    [
        ("eval.stop_confidences=[0.3,1.0]", "eval.stop_confidences"),
        ("eval.stop_confidences=[-0.1]", "eval.stop_confidences"),
        ("eval.false_goal_budgets=[0.0]", "eval.false_goal_budgets"),
        ("eval.stop_validation_seed=54321", "eval.stop_validation_seed"),
        ("reward.arrival_test=chi2", "reward.arrival_test"),
    ],
)
def test_bad_stop_rule_settings_fail_in_one_line_naming_the_key(override, key):
    from failsafe_nav.config import ConfigError

    with pytest.raises(ConfigError, match=key) as err:
        load_config([override])
    assert "\n" not in str(err.value)


def test_the_exact_rule_on_the_cpu_computes_the_rows_inside_the_radius_alone_with_the_same_answers():
    from tensordict import TensorDict

    from failsafe_nav.transforms.arrival import arrival_probability
    from failsafe_nav.transforms.stop_rule import StopRule

    generator = torch.Generator().manual_seed(0)
    b = 64
    goal = torch.randn(b, 2, generator=generator)
    offset = 0.6 * torch.randn(b, 2, generator=generator)  # about half of the rows inside 0.5 m
    root = 0.1 * torch.randn(b, 3, 3, generator=generator)
    covariance = root @ root.transpose(1, 2)
    covariance[3, 0, 1] = 5.0  # not symmetric: NaN, never declares
    td = TensorDict(
        {
            "pose_estimate": torch.cat([goal + offset, torch.zeros(b, 1)], -1),
            "goal": goal,
            "pose_covariance": covariance,
            "goal_distance": offset.norm(dim=-1, keepdim=True),
        },
        [b],
    )
    rule = StopRule(0.5, 0.6)
    inside = td["goal_distance"] < 0.5
    everywhere = inside & (arrival_probability(offset, covariance, 0.5) >= 0.6)[:, None]
    assert 5 < int(inside.sum()) < b - 5 and int(everywhere.sum()) > 2
    assert torch.equal(rule.passes(td), everywhere)
    nobody = td.clone().set("goal_distance", torch.ones(b, 1))
    assert not rule.passes(nobody).any()
