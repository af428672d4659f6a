"""Checkpoint selection per family of the training mix (``train.select_by``) and the budget study's
held-out evaluations inside one run (``train.evaluate_at_frames``), issue 40."""

import json

import pytest
import torch
from torchrl.data import Categorical

from failsafe_nav import load_config
from failsafe_nav.agents.dqn import DQNAgent
from failsafe_nav.arguments import ConfigError, build_from
from failsafe_nav.pipeline import run_parts
from failsafe_nav.training.validation import Validation, validation_env_count
from tests.helpers import quiet_overrides, read_logs

TIMINGS = ("train_seconds", "train_frames_per_s", "wall_seconds")


def test_a_family_rule_needs_a_mixed_training_map():
    cfg = load_config(["map=scatter", "train.select_by=worst_family"])
    with pytest.raises(
        ConfigError, match=r"^train.select_by=worst_family validates each family .* train.select_by=mix"
    ):
        validation_env_count(cfg, build_from(cfg.map))
    mixed = load_config(["map=route_mix", "train.select_by=mean_family", "train.validation_episodes=50"])
    assert validation_env_count(mixed, build_from(mixed.map)) == 6 * 50  # scatter .. inlet, 50 each
    assert validation_env_count(load_config(["map=route_mix"]), build_from(mixed.map)) == 200


@pytest.mark.parametrize("rule", ["worst_family", "mean_family"])
def test_each_family_plays_its_own_validation_episodes_and_the_rule_scores_them(rule):
    cfg = load_config(
        ["map=route_mix", f"train.select_by={rule}", "train.validation_episodes=6", "agent.hidden_sizes=[16]"]
    )
    parts = run_parts(cfg)
    validation = Validation(parts, cfg, torch.device("cpu"))
    assert list(validation.envs) == ["scatter", "clusters", "perimeter", "corridor", "strait", "inlet"]
    agent = DQNAgent(cfg.agent, 74, Categorical(5), "cpu")
    summary = validation.run(agent.actor.eval())
    success = [family["success_rate"] for family in summary["families"].values()]
    returns = [family["mean_return"] for family in summary["families"].values()]
    expected = min(success) if rule == "worst_family" else sum(success) / 6
    assert summary["score"] == (pytest.approx(expected), pytest.approx(sum(returns) / 6))
    # the pooled summary is over the 36 episodes: each family weighs its 6
    assert summary["success_rate"] == pytest.approx(sum(success) / 6)
    assert summary["mean_return"] == pytest.approx(sum(returns) / 6, rel=1e-5)
    assert len({round(r, 3) for r in returns}) > 1  # the families are different maps
    again = validation.run(agent.actor)  # every validation plays the same episodes
    assert again["families"] == summary["families"]
    # each family's env draws only that family's maps: a strait scene is its channel's landmarks
    strait = validation.envs["strait"].base_env
    alone = build_from(cfg.map.components.strait).generate(6, torch.Generator().manual_seed(0), "cpu")
    assert strait.num_landmark_slots == parts.map_generator.max_landmarks >= alone.num_slots


@pytest.mark.slow
def test_a_budget_inside_a_run_is_the_run_that_stopped_there_and_changes_nothing_after_it(tmp_path):
    from failsafe_nav.training.trainer import Trainer

    def train(name, *extra):
        overrides = quiet_overrides(
            tmp_path,
            "map=route_mix",
            "train.select_by=worst_family",
            "train.validation_episodes=4",
            "train.validation_every_frames=512",
            "recorder=none",
            *extra,
        )
        Trainer(load_config(overrides), tmp_path / name).train()
        return tmp_path / name

    def metrics(folder):
        data = json.loads((folder / "metrics.json").read_text())
        return {k: v for k, v in data.items() if k not in (*TIMINGS, "config")}

    with_budget = train("with_budget", "train.total_frames=1536", "train.evaluate_at_frames=[1000]")
    stopped = train("stopped", "train.total_frames=1000")  # whole batches: 1024
    without = train("without", "train.total_frames=1536")
    budget = with_budget / "budgets" / "1000"  # named by the budget asked for
    assert metrics(budget) == metrics(stopped)  # the same held-out episodes, weights and figures
    assert metrics(budget)["train_frames"] == 1024 and metrics(budget)["selected_by"] == "worst_family"
    # its weights are the stopped run's best.pt, and load as a policy
    from failsafe_nav.training.checkpoint import load_checkpoint, load_policy

    kept = load_checkpoint(budget / "checkpoints" / "best.pt")["actor"]
    theirs = load_checkpoint(stopped / "checkpoints" / "best.pt")["actor"]
    assert kept.keys() == theirs.keys() and all(torch.equal(kept[k], theirs[k]) for k in kept)
    assert load_policy(budget) is not None
    assert metrics(with_budget) == metrics(without)  # the evaluation left training as it was
    assert read_logs(with_budget) == read_logs(without)
    curves = read_logs(without)
    assert {f"eval/family/{name}/success_rate.csv" for name in ("strait", "inlet")} <= set(curves)
    # the report reads each budget as a run of its own, its total frames among its overrides
    from failsafe_nav.reporting.aggregate import AS_TRAINED, find_runs

    runs = {tuple(run.overrides): run for run in find_runs(tmp_path).complete}
    assert set(runs) == {
        ("with_budget", "train.total_frames=1536"),
        ("with_budget", "train.total_frames=1000"),
        ("stopped",),
        ("without",),
    }
    at_budget = runs[("with_budget", "train.total_frames=1000")].evaluations[AS_TRAINED]
    assert at_budget["success_rate"] == runs[("stopped",)].evaluations[AS_TRAINED]["success_rate"]
    assert at_budget["train_frames"] == 1024


def test_a_budget_is_reported_while_its_run_goes_on(tmp_path):
    from failsafe_nav.reporting.aggregate import AS_TRAINED, find_runs

    run = tmp_path / "seed=3"
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "overrides.yaml").write_text("- seed=3\n- train.total_frames=4000000\n")
    (run / "config.yaml").write_text("train:\n  total_frames: 4000000\n")
    (run / "checkpoints").mkdir()
    for frames, success in ((400000, 0.4), (1600000, 0.5)):
        (run / "budgets" / str(frames)).mkdir(parents=True)
        (run / "budgets" / str(frames) / "metrics.json").write_text(json.dumps({"success_rate": success}))
    found = find_runs(tmp_path)
    assert [(r.overrides, r.evaluations[AS_TRAINED]["success_rate"]) for r in found.complete] == [
        (["seed=3", "train.total_frames=400000"], 0.4),
        (["seed=3", "train.total_frames=1600000"], 0.5),
    ]
    assert list(found.incomplete) == [run]  # the run itself, at 4M frames, not yet
