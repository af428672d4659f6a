import csv
import json

import numpy as np
import pytest
import yaml

from failsafe_nav.report import main as report
from failsafe_nav.reporting.aggregate import rechosen_operating_points

RATES = {"success_rate": 0.0, "collision_rate": 0.0, "lost_rate": 0.0, "false_goal_rate": 0.0, "timeout_rate": 0.0}


def metrics(success: float, rmse: float) -> dict:
    return {
        **RATES,
        "success_rate": success,
        "collision_rate": 1 - success,
        "position_error_rmse": rmse,
        "position_error_max": 2 * rmse,
        "lost_step_fraction": 0.1,
        "path_length": 10.0,
        "spl": success / 2,
        "mean_return": 100 * success,
        "episodes": 50,
        "landmarks_mapped_mean": 6.0,
        "duplicate_fraction": 0.01,
        "landmark_error_mean": 0.08,
    }


def write_trace(path, steps: int = 4):
    pose = np.zeros((steps + 1, 1, 3), np.float32)
    pose[:, 0, 0] = np.arange(steps + 1)
    np.savez(
        path,
        lengths=np.array([steps]),
        pose=pose,
        pose_estimate=pose + 0.1,
        success=np.eye(1, steps + 1, steps, dtype=bool).T,
        collision=np.zeros((steps + 1, 1), bool),
        lost=np.zeros((steps + 1, 1), bool),
        static_landmarks=np.array([[[2.0, 1.0]]], np.float32),
        static_landmark_mask=np.array([[True]]),
        static_goal=np.array([[4.0, 0.0]], np.float32),
        static_bounds=np.array([[-5, -5, 10, 10]], np.float32),
    )


def write_run(
    root, overrides: list[str], trained: dict, under: dict | None = None, finished: bool = True, name: str = ""
):
    run = root / (name or ",".join(o.lstrip("+") for o in overrides))
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(overrides))
    (run / ".hydra" / "config.yaml").write_text("seed: 0\n")
    if not finished:
        return run
    (run / "metrics.json").write_text(json.dumps(trained))
    write_trace(run / "trajectories.npz")
    if under is not None:
        (run / "eval_under" / "particle_filter").mkdir(parents=True)
        (run / "eval_under" / "particle_filter" / "metrics.json").write_text(json.dumps(under))
        write_trace(run / "eval_under" / "particle_filter" / "trajectories.npz")
    scalars = run / "logs" / "train" / "scalars" / "train"
    scalars.mkdir(parents=True)
    (scalars / "episodes.csv").write_text("256,10\n512,25\n768,40\n")
    (scalars / "episode_return.csv").write_text("256,-100\n512,50\n768,200\n")
    return run


@pytest.fixture
def sweep(tmp_path):
    for seed, (a, b) in enumerate([(0.8, 0.6), (0.6, 0.2)]):
        write_run(
            tmp_path,
            ["localiser=particle_filter", "reward=failsafe", f"seed={seed}", "+experiment=paper_ablation"],
            metrics(a, 0.2),
            metrics(a, 0.2),
        )
        write_run(
            tmp_path,
            ["localiser=particle_filter", "reward=baseline", f"seed={seed}", "+experiment=paper_ablation"],
            metrics(b, 0.5),
            metrics(b, 0.5),
        )
    return tmp_path


@pytest.mark.slow
def test_report_aggregates_arms_over_seeds(sweep):
    assert report([str(sweep)]) == 0
    rows = list(csv.DictReader((sweep / "report" / "report.csv").open()))
    by_arm = {(row["arm"], row["evaluation"]): row for row in rows}
    assert set(by_arm) == {
        ("reward=baseline", "as trained"),
        ("reward=failsafe", "as trained"),
        ("reward=baseline", "particle_filter"),
        ("reward=failsafe", "particle_filter"),
    }
    failsafe = by_arm["reward=failsafe", "particle_filter"]
    assert failsafe["seeds"] == "2" and failsafe["seed_list"] == "0 1" and failsafe["episodes"] == "100"
    assert float(failsafe["success_rate_mean"]) == pytest.approx(0.7)
    assert float(failsafe["success_rate_std"]) == pytest.approx(np.std([0.8, 0.6], ddof=1))
    assert float(by_arm["reward=baseline", "as trained"]["position_error_rmse_mean"]) == pytest.approx(0.5)
    # each run's own figures, the ones the means are taken of
    seeds = list(csv.DictReader((sweep / "report" / "runs.csv").open()))
    assert len(seeds) == 8 and {row["seed"] for row in seeds} == {"0", "1"}
    mine = [row for row in seeds if row["arm"] == "reward=failsafe" and row["evaluation"] == "particle_filter"]
    assert [(row["seed"], float(row["success_rate"])) for row in mine] == [("0", 0.8), ("1", 0.6)]
    text = (sweep / "report" / "report.md").read_text()
    assert "| reward=failsafe | 2 | 70.0 ± 14.1 |" in text
    assert "| landmarks mapped | duplicates % | landmark error m |" in text
    assert "| 6.00 ± 0.00 | 1.0 ± 0.0 | 0.08 ± 0.00 |" in text  # the map's figures, last in every row
    for name in ("learning_curves.png", "trajectories_as_trained.png", "trajectories_particle_filter.png"):
        assert (sweep / "report" / name).stat().st_size > 10_000


@pytest.mark.slow
def test_incomplete_runs_are_listed_and_never_overwrite_a_report(sweep, capsys):
    assert report([str(sweep)]) == 0
    complete = (sweep / "report" / "report.md").read_text()
    write_run(sweep, ["localiser=ground_truth", "reward=failsafe", "seed=0"], {}, finished=False)
    failed = write_run(sweep, ["localiser=ground_truth", "reward=baseline", "seed=0"], {}, finished=False)
    (failed / "error.txt").write_text("config error: env.dt=-1.0 is not allowed: expected a number > 0\n")
    assert report([str(sweep)]) == 1
    err = capsys.readouterr().err
    assert "2 incomplete run(s)" in err and "no metrics.json" in err and "env.dt=-1.0 is not allowed" in err
    assert (sweep / "report" / "report.md").read_text() == complete
    partial = (sweep / "report_partial" / "report.md").read_text()
    assert "reward=failsafe" in partial and "ground_truth" not in partial


def test_no_runs_writes_nothing(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert report([str(tmp_path / "empty")]) == 2
    assert "no complete training runs" in capsys.readouterr().err
    assert list((tmp_path / "empty").iterdir()) == []
    assert report([str(tmp_path / "missing")]) == 2


@pytest.mark.slow
def test_rliable_statistics_on_a_sweep_with_a_known_winner(tmp_path, monkeypatch):
    import functools

    from failsafe_nav.reporting import statistics
    from failsafe_nav.reporting.aggregate import find_runs

    # 200 resamples, not the report's 2,000: the bounds below hold with either, in a tenth of the time
    compare = functools.partial(statistics.compare, reps=200)
    monkeypatch.setattr(statistics, "compare", compare)

    baseline = [0.50, 0.55, 0.60, 0.40, 0.45]
    belief = [0.85, 0.90, 0.80, 0.95, 0.70]  # every seed beats every baseline seed
    failsafe = [0.50, 0.52, 0.58, 0.42, 0.47]
    for noise in ("default", "x7"):
        for arm, values in (("baseline", baseline), ("belief", belief), ("failsafe", failsafe)):
            for seed, success in enumerate(values):
                write_run(
                    tmp_path,
                    [f"noise={noise}", f"arm={arm}", f"seed={seed}", "+experiment=failsafe_study"],
                    metrics(success, 0.1),
                )
    runs = find_runs(tmp_path).complete
    comparisons = compare(runs, "as trained")
    assert [c.context for c in comparisons] == ["noise=default", "noise=x7"]
    c = comparisons[0]
    assert c.seeds == {"baseline": 5, "belief": 5, "failsafe": 5}
    # IQM of 5 seeds: the mean of the middle 3 (rliable trims 25% each side)
    assert c.iqm["belief"][0] == pytest.approx(0.85) and c.iqm["baseline"][0] == pytest.approx(0.50)
    assert c.mean["belief"][0] == pytest.approx(np.mean(belief))
    low, high = c.iqm["belief"][1:]
    assert 0.70 <= low <= 0.85 <= high <= 0.95
    assert c.improvement["belief"] == (1.0, 1.0, 1.0)  # P(belief seed > baseline seed) = 1 in every resample
    p, low, high = c.improvement["failsafe"]
    assert 0.3 < p < 0.7 and low < 0.5 < high  # not distinguishable from the baseline
    assert "baseline" not in c.improvement
    flipped = compare(runs, "as trained", reference="belief")[0]
    assert flipped.improvement["baseline"] == (0.0, 0.0, 0.0)

    assert report([str(tmp_path)]) == 0
    text = (tmp_path / "report" / "report.md").read_text()
    assert text.startswith(f"# Report: {tmp_path.name}\n") and str(tmp_path.parent) not in text  # no machine paths
    assert "| belief | 5 | 85.0 [" in text and "| 1.00 [1.00, 1.00] |" in text
    assert (tmp_path / "report" / "rliable_as_trained_improvement_noise=default.png").is_file()
    assert (tmp_path / "report" / "rliable_as_trained_intervals_noise=x7.png").is_file()


@pytest.mark.slow
def test_oracle_planner_rows_sit_beside_the_learned_arms_of_their_noise(tmp_path):
    from failsafe_nav.reporting.aggregate import find_runs
    from failsafe_nav.reporting.statistics import compare

    for noise in ("default", "x3"):
        for arm, values in (("baseline", [0.4, 0.5, 0.45]), ("belief_stop", [0.6, 0.65, 0.7])):
            for seed, success in enumerate(values):
                write_run(tmp_path / "learned", [f"noise={noise}", f"arm={arm}", f"seed={seed}"], metrics(success, 0.1))
        for agent, success in (("coastal_planner", 0.8), ("shortest_planner", 0.3)):
            overrides = [f"agent={agent}", "arm=belief_stop", f"noise={noise}", "seed=0"]
            write_run(tmp_path / "oracle_planners", overrides, metrics(success, 0.1))
    comparisons = compare(find_runs(tmp_path).complete, "as trained", reps=200)  # few resamples: the fast tier
    assert [c.context for c in comparisons] == ["noise=default", "noise=x3"]
    c = comparisons[0]
    assert c.seeds == {"baseline": 3, "belief_stop": 3, "coastal_planner": 1, "shortest_planner": 1}
    assert c.improvement["coastal_planner"] == (1.0, 1.0, 1.0)
    assert c.improvement["shortest_planner"] == (0.0, 0.0, 0.0)


def test_teacher_arms_are_compared_with_the_reference_named_by_its_override(tmp_path):
    from failsafe_nav.reporting.aggregate import find_runs
    from failsafe_nav.reporting.statistics import compare

    for teacher, values in (("none", [0.4, 0.5, 0.45]), ("coastal_planner", [0.6, 0.65, 0.7])):
        for seed, success in enumerate(values):
            overrides = ["+experiment=teacher_study", f"teacher={teacher}", "agent=dqn", f"seed={seed}"]
            write_run(tmp_path, overrides, metrics(success, 0.1))
    # the command line's --reference teacher=none reaches compare as its value (report.py)
    (c,) = compare(find_runs(tmp_path).complete, "as trained", reference="none", reps=200)
    assert c.seeds == {"coastal_planner": 3, "none": 3}
    assert c.improvement["coastal_planner"] == (1.0, 1.0, 1.0)


@pytest.mark.slow
def test_agents_are_compared_by_name_and_plumbing_overrides_make_no_arm(tmp_path):
    from failsafe_nav.reporting import statistics
    from failsafe_nav.reporting.aggregate import AS_TRAINED, Run

    def run(agent, seed, success):
        overrides = [f"agent={agent}", f"seed={seed}", "train.progress_bar=false", "recorder.episodes=1"]
        return Run(tmp_path / f"{agent}{seed}", overrides, {AS_TRAINED: {"success_rate": success}})

    runs = [run("dqn", s, 0.8) for s in range(3)] + [run("ppo", s, 0.9) for s in range(3)]
    assert runs[0].arm_overrides == ("agent=dqn",)
    (comparison,) = statistics.compare(runs, AS_TRAINED, reference="dqn")
    assert comparison.context == "all runs" and comparison.improvement["ppo"][0] == 1.0
    (missing,) = statistics.compare(runs, AS_TRAINED, reference="drqn")
    assert "| ppo | 3 |" in statistics.markdown([missing]) and "n/a (no drqn arm here)" in statistics.markdown(
        [missing]
    )


@pytest.mark.parametrize(
    "arms, reference, expected",
    [  # (overrides, success) per arm; the arm names the comparison gives and each one's P(arm > reference)
        (
            [(["agent=dqn"], 0.8), (["agent=ppo"], 0.9), (["agent=ppo", "agent.hidden_sizes=[128,128]"], 0.7)],
            "dqn",
            {"ppo": 1.0, "ppo,agent.hidden_sizes=[128,128]": 0.0},
        ),
        (
            [
                (["teacher=none"], 0.5),
                (["teacher=coastal_planner"], 0.4),
                (["teacher=coastal_planner", "teacher.policy.clearance=2.0"], 0.6),
            ],
            "none",
            {"coastal_planner": 0.0, "coastal_planner,teacher.policy.clearance=2.0": 1.0},
        ),
    ],
)
def test_an_agents_or_teachers_own_options_make_another_arm_compared_with_the_others(
    tmp_path, arms, reference, expected
):
    from failsafe_nav.reporting import statistics
    from failsafe_nav.reporting.aggregate import AS_TRAINED, Run

    runs = [
        Run(tmp_path / f"{i}{s}", [*overrides, f"seed={s}"], {AS_TRAINED: {"success_rate": success}})
        for i, (overrides, success) in enumerate(arms)
        for s in range(3)
    ]
    # 200 bootstrap draws: the point estimates asserted here do not depend on them
    (comparison,) = statistics.compare(runs, AS_TRAINED, reference=reference, reps=200)
    assert comparison.context == "all runs"
    assert set(comparison.seeds) == {reference, *expected}
    assert {arm: comparison.improvement[arm][0] for arm in expected} == expected


def stop_rules_section(plain: float, strict: float, fg_strict: float, ece_bins: tuple[int, int]) -> dict:
    """A metrics.json stop_rules section: the plain rule and c=0.9, c=0.9's two reliability bins (0.5, 0.9)."""
    count = [0] * 10
    count[5], count[9] = ece_bins
    diagram = {
        "count": count,
        "mean_probability": [0.55 if c and i == 5 else 0.92 if c else None for i, c in enumerate(count)],
        "success_rate": [0.5 if c and i == 5 else 1.0 if c else None for i, c in enumerate(count)],
        "expected_calibration_error": 0.06,
        "declarations": sum(count),
    }
    rules = {
        "plain": {"confidence": 0.0, "success_rate": plain, "false_goal_rate": 0.3, "declarable_rate": 0.9},
        "c=0.9": {"confidence": 0.9, "success_rate": strict, "false_goal_rate": fg_strict, "declarable_rate": 0.7,
                  "calibration_error": 0.06, "reliability": diagram},
    }  # fmt: skip
    point = {"rule": "c=0.9", "success_rate": strict, "false_goal_rate": fg_strict, "declarable_rate": 0.7,
             "calibration_error": 0.06}  # fmt: skip
    return {
        "rules": rules,
        "operating_points": [{"false_goal_budget": 0.05, **point}, {"false_goal_budget": 0.1, **point}],
        "closest_believed_approach_inside": 0.8,
    }


def test_reports_show_each_arms_stop_rules_and_operating_points(tmp_path):
    for seed, strict in enumerate([0.4, 0.6]):
        for arm, scale in (("belief_stop", 1.0), ("baseline", 0.5)):
            trained = {**metrics(0.5, 0.1), "stop_rules": stop_rules_section(0.6, scale * strict, 0.02, (10, 30))}
            write_run(tmp_path, [f"arm={arm}", f"seed={seed}"], trained)
    assert report([str(tmp_path)]) == 0
    text = (tmp_path / "report" / "report.md").read_text()
    assert "stop_rules_as_trained.png" in text and (tmp_path / "report" / "stop_rules_as_trained.png").is_file()
    rows = {row["arm"]: row for row in csv.DictReader((tmp_path / "report" / "report.csv").open())}
    assert float(rows["arm=belief_stop"]["success_at_5pct_false_goals_mean"]) == pytest.approx(0.5)
    assert float(rows["arm=baseline"]["success_at_10pct_false_goals_mean"]) == pytest.approx(0.25)
    assert float(rows["arm=baseline"]["calibration_error_at_10pct_false_goals_mean"]) == pytest.approx(0.06)
    assert float(rows["arm=baseline"]["declarable_at_5pct_false_goals_mean"]) == pytest.approx(0.7)
    assert "50.0 ± 14.1" in text  # success at <= 5% false goals of belief_stop, in %
    assert "| declarable at <= 5% % |" in text and "| ECE at <= 10% |" in text


def test_stop_confidences_choose_the_points_again_on_a_coarser_grid_and_refuse_runs_that_cannot(tmp_path, capsys):
    def rule(confidence, success, false_goals):
        return {"confidence": confidence, "success_rate": success, "false_goal_rate": false_goals,
                "success_rate_ci95": [success - 0.05, success + 0.05]}  # fmt: skip

    section = stop_rules_section(0.6, 0.3, 0.02, (10, 30))
    section["rules"] = {"plain": rule(0.0, 0.6, 0.3), "c=0.5": rule(0.5, 0.55, 0.08), "c=0.9": rule(0.9, 0.3, 0.02)}
    # on validation c=0.5 meets both budgets with more success than c=0.9: the run chose it
    section["validation_rules"] = {
        "plain": rule(0.0, 0.6, 0.3), "c=0.5": rule(0.5, 0.5, 0.04), "c=0.9": rule(0.9, 0.35, 0.01)
    }  # fmt: skip
    section["operating_points"] = rechosen_operating_points(section, None, [0.05, 0.1])
    assert [p["rule"] for p in section["operating_points"]] == ["c=0.5", "c=0.5"]
    write_run(tmp_path, ["arm=belief_stop", "seed=0"], {**metrics(0.5, 0.1), "stop_rules": section})
    assert report([str(tmp_path), "--out", str(tmp_path / "all")]) == 0
    assert report([str(tmp_path), "--out", str(tmp_path / "coarse"), "--stop-confidences", "0.9"]) == 0
    for out, expected in (("all", 0.55), ("coarse", 0.3)):  # held-out success of c=0.5, then of c=0.9
        (row,) = csv.DictReader((tmp_path / out / "report.csv").open())
        assert float(row["success_at_5pct_false_goals_mean"]) == float(row["success_at_10pct_false_goals_mean"])
        assert float(row["success_at_10pct_false_goals_mean"]) == pytest.approx(expected)
    assert "(chosen again on the plain rule and c = 0.9 alone)" in (tmp_path / "coarse" / "report.md").read_text()
    # a run without validation rules, or without the confidence asked for, is left out with the reason
    del section["validation_rules"]
    write_run(tmp_path, ["arm=baseline", "seed=0"], {**metrics(0.5, 0.1), "stop_rules": section})
    assert report([str(tmp_path), "--out", str(tmp_path / "old"), "--stop-confidences", "0.9"]) == 1
    assert "keep no validation rates" in capsys.readouterr().err
    # no run holds c=0.7: every run left out, nothing written
    assert report([str(tmp_path), "--out", str(tmp_path / "other"), "--stop-confidences", "0.7"]) == 2
    assert "holds no rule c=0.7" in capsys.readouterr().err and not (tmp_path / "other").exists()
    with pytest.raises(SystemExit) as exit_:
        report([str(tmp_path), "--stop-confidences", "0.7,high"])
    assert exit_.value.code == 2 and "is not a comma-separated list of confidences" in capsys.readouterr().err


def test_pooling_seeds_averages_the_rules_and_pools_each_rules_own_reliability_bins():
    from failsafe_nav.reporting.stop_rule_figure import pool_stop_rules

    pooled = pool_stop_rules(
        [stop_rules_section(0.6, 0.4, 0.02, (10, 30)), stop_rules_section(0.8, 0.6, 0.04, (30, 10))]
    )
    assert pooled["rules"]["c=0.9"]["success_rate"] == pytest.approx(0.5)
    assert pooled["rules"]["c=0.9"]["false_goal_rate"] == pytest.approx(0.03)
    assert pooled["shown_rule"] == "c=0.9" and "reliability" not in pooled["rules"]["plain"]
    reliability = pooled["rules"]["c=0.9"]["reliability"]
    assert reliability["count"][5] == 40 and reliability["count"][9] == 40 and reliability["declarations"] == 80
    # both bins: |0.5 - 0.55| and |1.0 - 0.92|, half the declarations each
    assert reliability["expected_calibration_error"] == pytest.approx(0.5 * 0.05 + 0.5 * 0.08)


def test_report_columns_follow_the_false_goal_budgets(tmp_path):
    section = stop_rules_section(0.6, 0.4, 0.02, (10, 30))
    section["operating_points"][0]["false_goal_budget"] = 0.025
    write_run(tmp_path, ["arm=belief_stop", "seed=0"], {**metrics(0.5, 0.1), "stop_rules": section})
    assert report([str(tmp_path)]) == 0
    (row,) = csv.DictReader((tmp_path / "report" / "report.csv").open())
    assert float(row["success_at_2.5pct_false_goals_mean"]) == pytest.approx(0.4)
    assert "success_at_5pct_false_goals_mean" not in row
    assert "success at <= 2.5% false goals %" in (tmp_path / "report" / "report.md").read_text()


@pytest.mark.slow
def test_a_sweep_with_many_shared_overrides_gets_every_plot_under_short_names(tmp_path):
    """20 overrides every run shares and 6 arms: report.md with every plot, no file name over 100
    characters, and the shared overrides in no comparison's context."""
    shared = [f"env.option_{i:02d}={i * 1.25}" for i in range(18)] + ["env.max_steps=200", "train.total_frames=4000"]
    for k in range(6):
        for seed in range(3):
            overrides = [*shared, f"arm=arm_{k}", f"seed={seed}"]
            trained = metrics(0.3 + 0.1 * k + 0.01 * seed, 0.2)
            run = write_run(tmp_path / "sweep", overrides, trained, name=f"job{k}_{seed}")
            assert len(run.name) < 20  # a sweep's own subdir names are short (hashed): this test's too
    assert report([str(tmp_path / "sweep")]) == 0
    out = tmp_path / "sweep" / "report"
    names = [p.name for p in out.iterdir()]
    assert max(len(n) for n in names) <= 100, max(names, key=len)
    assert any(n.startswith("rliable_as_trained_intervals_") for n in names)
    assert any(n.startswith("learning_curves") for n in names) and "report.md" in names
    from failsafe_nav.reporting.aggregate import find_runs
    from failsafe_nav.reporting.statistics import compare

    contexts = {c.context for c in compare(find_runs(tmp_path / "sweep").complete, "as trained")}
    assert contexts and not any("env.option" in c or "train.total_frames" in c for c in contexts)


def test_file_tags_are_short_stable_and_distinct():
    from failsafe_nav.reporting.statistics import MAX_TAG, file_tag

    long_a = ",".join(f"env.option_{i}={i}" for i in range(30))
    long_b = long_a.replace("option_29=29", "option_29=30")
    assert file_tag("noise=x3,localiser=ekf_slam") == "noise=x3_localiser=ekf_slam"
    assert len(file_tag(long_a)) == MAX_TAG and file_tag(long_a) == file_tag(long_a)
    assert file_tag(long_a) != file_tag(long_b)


def test_learning_curves_run_on_frames_unless_asked_for_episodes(tmp_path):
    from failsafe_nav.reporting.plots import learning_curve

    run = write_run(tmp_path, ["arm=baseline", "seed=0"], metrics(0.5, 0.1))
    frames, returns = learning_curve(run)
    assert frames.tolist() == [256.0, 512.0, 768.0] and returns.tolist() == [-100.0, 50.0, 200.0]
    episodes, _ = learning_curve(run, "episodes")
    assert episodes.tolist() == [10.0, 25.0, 40.0]


@pytest.mark.parametrize("arms", [1, 2, 6])
def test_rliable_panels_keep_their_labels_apart(arms):
    import matplotlib

    matplotlib.use("Agg")
    from failsafe_nav.reporting.statistics import Comparison, improvement_figure, interval_figure

    names = [f"arm_{i},reward.goal_confidence=0.8" for i in range(arms)]
    comparison = Comparison(
        "as_trained",
        "noise=default,env.max_steps=300,map=route_mix,train.total_frames=400000,agent.lr=0.0001",
        names[0],
        seeds=dict.fromkeys(names, 3),
        iqm={a: (0.5 + 0.05 * i, 0.4 + 0.05 * i, 0.6 + 0.05 * i) for i, a in enumerate(names)},
        mean={a: (0.26 + 0.04 * i, 0.24 + 0.04 * i, 0.28 + 0.04 * i) for i, a in enumerate(names)},
        improvement=dict.fromkeys(names[1:], (0.6, 0.5, 0.7)),
    )

    def boxes(figure, texts):
        figure.canvas.draw()
        renderer = figure.canvas.get_renderer()
        return [t.get_window_extent(renderer) for t in texts if t.get_text() and t.get_visible()]

    def overlap(a, b):
        return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1

    figure = interval_figure(comparison)
    (label,) = boxes(figure, figure.texts)
    drawn = [  # the tick labels inside each panel's limits (matplotlib keeps others, undrawn)
        label
        for ax in figure.axes
        for label, where in zip(ax.get_xticklabels(), ax.get_xticks())
        if min(ax.get_xlim()) <= where <= max(ax.get_xlim())
    ]
    ticks = boxes(figure, drawn)
    assert ticks and not any(overlap(label, tick) for tick in ticks)
    ticks.sort(key=lambda box: box.x0)  # both panels' tick labels, left to right: a visible gap between each
    assert all(right.x0 - left.x1 >= 5 for left, right in zip(ticks, ticks[1:])), [(b.x0, b.x1) for b in ticks]
    assert "\n" in next(t.get_text() for t in figure.texts if t.get_text())  # a long context wrapped, not cut
    if arms > 1:
        figure = improvement_figure(comparison)
        (title,) = boxes(figure, [ax.title for ax in figure.axes])
        headers = boxes(figure, [ax.yaxis.label for ax in figure.axes])  # rliable's "Algorithm X / Y", at the top
        assert headers and not any(overlap(title, header) for header in headers)
