"""``python -m failsafe_nav.report SWEEP_DIR``: tables and plots across the arms and seeds of a sweep.

Writes ``SWEEP_DIR/report/`` (``report.md``, ``report.csv``, ``runs.csv``: each run's own figures,
``learning_curves.png``,
``trajectories_<evaluation>.png``). With incomplete runs it lists them, reports the complete
ones into ``report_partial/`` (a complete report is never overwritten by a partial one) and exits 1.
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections import defaultdict
from pathlib import Path

from tqdm import tqdm

from failsafe_nav.config.overrides import override_value
from failsafe_nav.evaluation import OUTCOME_RATES, OUTCOMES
from failsafe_nav.reporting import statistics
from failsafe_nav.reporting.aggregate import (
    AS_TRAINED,
    aggregate,
    arm_labels,
    budgets_of,
    find_runs,
    per_run,
    reported_keys,
    stop_rule_key,
)
from failsafe_nav.reporting.markdown import pipe_table
from failsafe_nav.reporting.plots import plot_learning_curves, plot_trajectories
from failsafe_nav.reporting.stop_rule_figure import plot_stop_rules, pool_stop_rules
from failsafe_nav.transforms.stop_rule import check_confidences

EXIT_INCOMPLETE = 1
PERCENT = {
    *OUTCOME_RATES,
    "lost_step_fraction",
    "spl",
    "nees_within_95_fraction",
    "inside_at_timeout_rate",
    "duplicate_fraction",
}
HEADERS = {
    **{f"{outcome}_rate": f"{outcome.replace('_', ' ')} %" for outcome in OUTCOMES},
    "lost_step_fraction": "lost steps %",
    "position_error_rmse": "RMSE m",
    "position_error_max": "max err m",
    "path_length": "path m",
    "spl": "SPL %",
    "mean_return": "return",
    "heading_error_rmse": "heading RMSE rad",
    "position_nees_mean": "NEES mean",
    "position_nees_median": "NEES median",
    "nees_within_95_fraction": "NEES <= 5.99 %",
    "inside_at_timeout_rate": "inside at timeout %",
    "spread_at_goal_median": "spread at goal m",
    "landmarks_mapped_mean": "landmarks mapped",
    "duplicate_fraction": "duplicates %",
    "landmark_error_mean": "landmark error m",
}
STOP_RULE_HEADERS = {"success": "success at <= {}% false goals %", "declarable": "declarable at <= {}% %",
                     "calibration_error": "ECE at <= {}%"}  # fmt: skip


def header(key: str, budgets: list[float]) -> tuple[str, bool]:
    """A reported key's column header, and whether its cells are percentages."""
    if key in HEADERS:
        return HEADERS[key], key in PERCENT
    for budget in budgets:
        for figure, text in STOP_RULE_HEADERS.items():
            if key == stop_rule_key(figure, budget):
                return text.format(f"{100 * budget:g}"), figure != "calibration_error"
    raise KeyError(f"no header for the reported metric {key}")


def cell(row: dict, key: str, percent: bool) -> str:
    mean, std = row[f"{key}_mean"], row[f"{key}_std"]
    if mean is None:
        return "n/a"
    if percent:
        return f"{100 * mean:.1f} ± {100 * std:.1f}"
    return f"{mean:.2f} ± {std:.2f}"


def markdown_table(rows: list[dict], evaluation: str, budgets: list[float]) -> str:
    chosen = [row for row in rows if row["evaluation"] == evaluation]
    columns = [(key, *header(key, budgets)) for key in reported_keys(budgets)]
    return pipe_table(
        ["arm", "seeds", *(text for _, text, _ in columns)],
        ([row["arm"], str(row["seeds"]), *(cell(row, key, percent) for key, _, percent in columns)] for row in chosen),
    )


def plot_arm_stop_rules(runs, evaluation: str, path: Path) -> Path | None:
    """Each arm's stop-rule curve (rates averaged over its seeds) and pooled reliability diagram;
    None where no run of the evaluation scored stop rules."""
    labels = arm_labels(runs)
    by_arm = defaultdict(list)
    for run in runs:
        section = run.evaluations.get(evaluation, {}).get("stop_rules")
        if section:
            by_arm[labels[run.arm_overrides]].append(section)
    if not by_arm:
        return None
    plot_stop_rules({arm: pool_stop_rules(sections) for arm, sections in sorted(by_arm.items())}, path)
    return path


def write_csv(path: Path, rows: list[dict]) -> None:
    """``rows`` (dicts with the same keys) as a CSV file with a header."""
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def write_report(
    sweep_dir: Path,
    out_dir: Path,
    runs,
    episode: int,
    reference: str = "baseline",
    curves_by: str = "frames",
    stop_confidences: list[float] | None = None,
) -> list[Path]:
    """``report.md``, ``report.csv`` and the figures of ``runs`` in ``out_dir``; ``stop_confidences``:
    the confidences the runs' operating points were chosen again on (:func:`find_runs`), said in the text."""
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = aggregate(runs)
    budgets = budgets_of(runs)
    write_csv(out_dir / "report.csv", rows)
    write_csv(out_dir / "runs.csv", per_run(runs))
    evaluations = list(dict.fromkeys(row["evaluation"] for row in rows))
    written = [out_dir / "report.csv", out_dir / "runs.csv"]
    lines = [
        f"# Report: {sweep_dir.name}",  # the sweep's name, not this machine's path
        "",
        f"{len(runs)} runs. Each cell: mean ± standard deviation over seeds of each run's held-out "
        "evaluation (rates and SPL in %, localisation RMSE and max error in m, path length in m). "
        "Outcomes: success (the robot declared arrival and truly was within the goal tolerance), collision, "
        "lost (ended by the reward's lost rule: too few landmarks in view, or with reward=belief the belief "
        "too wide), false goal (declared arrival, truly not there), timeout (never declared; inside at timeout: "
        "those that ended truly inside the radius); lost steps: share of all steps on which that rule held. "
        "Stop rules (one rollout with the arrival test off, every confidence scored): success at each "
        "false-goal budget with the confidence chosen on validation episodes"
        + (
            f" (chosen again on the plain rule and c = {', '.join(f'{c:g}' for c in stop_confidences)} alone)"
            if stop_confidences is not None
            else ""
        )
        + "; declarable: share of episodes with a step truly inside the radius at which that rule's test "
        "passes, the bound no stop at that confidence can beat; ECE: expected calibration error of that "
        "rule's own declarations (n/a: runs evaluated before these were kept).",
        "",
    ]
    # shown on a terminal only (disable=None): the rliable bootstrap and the figures take 10-30 s
    for evaluation in tqdm(evaluations, desc="report", unit="evaluation", leave=False, disable=None):
        title = (
            "Evaluated with the localiser each arm trained with"
            if evaluation == AS_TRAINED
            else f"Evaluated under {evaluation}"
        )
        lines += [f"## {title}", "", markdown_table(rows, evaluation, budgets), ""]
        comparisons = statistics.compare(runs, evaluation, reference=reference)
        if comparisons:
            lines += [
                "Interquartile mean of true success over seeds with stratified-bootstrap 95% intervals, and the "
                "probability that a seed of the arm beats a seed of the reference (rliable):",
                "",
                statistics.markdown(comparisons),
            ]
            prefix = "rliable_" + evaluation.replace(" ", "_")
            for figure in statistics.plot(comparisons, out_dir, prefix):
                lines += [f"![{figure.stem}]({figure.name})", ""]
                written.append(figure)
        figure = plot_arm_stop_rules(runs, evaluation, out_dir / f"stop_rules_{evaluation.replace(' ', '_')}.png")
        if figure is not None:
            lines += [f"![stop rules, {evaluation}]({figure.name})", ""]
            written.append(figure)
        figure = plot_trajectories(
            runs, evaluation, episode, out_dir / f"trajectories_{evaluation.replace(' ', '_')}.png"
        )
        if figure is not None:
            lines += [f"![episode {episode}, {evaluation}]({figure.name})", ""]
            written.append(figure)
    curves = plot_learning_curves(runs, out_dir / "learning_curves.png", x=curves_by)
    if curves is not None:
        lines += ["## Learning curves", "", f"![learning curves]({curves.name})", ""]
        written.append(curves)
    lines += ["## Runs", ""] + [f"- `{run.path.relative_to(sweep_dir)}`" for run in runs]
    (out_dir / "report.md").write_text("\n".join(lines) + "\n")
    return [out_dir / "report.md", *written]


def confidence_list(text: str) -> list[float]:
    """``0.7,0.8`` as [0.7, 0.8] (each in [0, 1): the stop rules' own check); argparse's one-line error
    for anything else."""
    try:
        values = [float(c) for c in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of confidences") from None
    try:
        return check_confidences(values, repr(text))
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m failsafe_nav.report", description=__doc__.splitlines()[0])
    parser.add_argument("sweep_dir", type=Path, help="a multirun sweep dir (or any dir holding training runs)")
    parser.add_argument("--out", type=Path, default=None, help="where to write (default: SWEEP_DIR/report)")
    parser.add_argument("--episode", type=int, default=0, help="which traced evaluation episode to draw")
    parser.add_argument(
        "--reference",
        default="baseline",
        help="the reference arm: its agent=, arm= or reward= value, or that override (default: baseline)",
    )
    parser.add_argument(
        "--curves-by",
        choices=("frames", "episodes"),
        default="frames",
        help="the learning curves' x axis (default: frames, which compares arms at equal cost)",
    )
    parser.add_argument(
        "--stop-confidences",
        type=confidence_list,
        default=None,
        metavar="C,C,...",
        help="choose the <= 5%% and <= 10%% false-goal points again on these confidences alone (a subset of "
        "each run's eval.stop_confidences; the plain rule always): a sweep scored on a fine grid reported "
        "on a coarser one, with no new rollout (default: the points each run chose)",
    )
    args = parser.parse_args(argv)
    if not args.sweep_dir.is_dir():
        print(f"report: {args.sweep_dir} is not a directory", file=sys.stderr)
        return 2
    found = find_runs(args.sweep_dir, args.stop_confidences)
    if found.incomplete:
        print(f"report: {len(found.incomplete)} incomplete run(s), left out:", file=sys.stderr)
        for path, why in found.incomplete.items():
            print(f"  {path}: {why}", file=sys.stderr)
    if not found.complete:
        print(f"report: no complete training runs below {args.sweep_dir}; nothing written", file=sys.stderr)
        return 2
    out_dir = args.out or args.sweep_dir / ("report_partial" if found.incomplete else "report")
    try:
        reference = override_value(args.reference) if "=" in args.reference else args.reference
        written = write_report(
            args.sweep_dir, out_dir, found.complete, args.episode, reference, args.curves_by, args.stop_confidences
        )
    except IndexError as err:
        print(f"report: {err}", file=sys.stderr)
        return 2
    print(f"report of {len(found.complete)} runs: " + ", ".join(str(p) for p in written))
    return EXIT_INCOMPLETE if found.incomplete else 0


if __name__ == "__main__":
    sys.exit(main())
