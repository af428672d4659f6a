"""rliable statistics across the seeds of a sweep: interquartile mean with stratified-bootstrap
confidence intervals, and the probability that an arm beats the reference arm.

Arms are compared within a *context*: the runs that share every arm override except the compared
one (``arm`` or ``reward``), e.g. all rewards at ``noise=x7``. The reference arm is the one whose
compared override is ``baseline`` unless told otherwise. Scores are each run's true success rate on
one evaluation (one task), so the bootstrap is over seeds (Agarwal et al., NeurIPS 2021).
"""

from __future__ import annotations

import hashlib
import warnings
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from failsafe_nav.config.overrides import override_key, override_value, without_keys
from failsafe_nav.reporting.aggregate import Run

# the override that names an arm, first found wins: an oracle planner's agent=, else a teacher= (the
# teacher study), else the reward's arm= or reward=
COMPARED_KEYS = ("agent", "teacher", "arm", "reward")
# an agent= arm is compared with the learned arms of the same context: the stop rule it runs under is not context
CONTEXT_FREE_UNDER_AGENT = ("arm", "reward")
OWN_OPTIONS_MAKE_AN_ARM = ("agent", "teacher")
REFERENCE = "baseline"
BOOTSTRAP_REPS = (
    2000  # rliable's default is 50,000; 2,000 moves a 95% bound by < 0.01 here and takes a tenth of the time
)


MAX_TAG = 60  # characters of a context in a file name: with its prefix a name stays under 100


def file_tag(context: str) -> str:
    """``context`` as a short, stable file-name part: its safe characters, cut to ``MAX_TAG`` with a
    hash of the whole when longer (so two long contexts never share a name)."""
    tag = "".join(ch if ch.isalnum() or ch in "=-" else "_" for ch in context)
    if len(tag) <= MAX_TAG:
        return tag
    return f"{tag[: MAX_TAG - 9]}_{hashlib.sha1(context.encode()).hexdigest()[:8]}"


def shared_overrides(runs: list[Run]) -> set[str]:
    """The arm overrides every run has: no comparison's context (they differ between no runs)."""
    sets = [set(run.arm_overrides) for run in runs]
    return set.intersection(*sets) if sets else set()


def split_arm(run: Run, shared: set[str] = frozenset()) -> tuple[str, str, str]:
    """(compared key, its value, the context: the other arm overrides joined, without those all runs
    share) of ``run``."""
    overrides = [o for o in run.arm_overrides if o not in shared]
    for key in COMPARED_KEYS:
        for override in overrides:
            if override_key(override) == key:
                rest = [o for o in overrides if o != override]
                value = override_value(override)
                if key == "agent":
                    rest = without_keys(rest, CONTEXT_FREE_UNDER_AGENT)
                if key in OWN_OPTIONS_MAKE_AN_ARM:
                    # its own options (agent.hidden_sizes=..., teacher.policy.clearance=...) make another
                    # arm, not a context (a context without the reference arm would drop it from the table)
                    own = [o for o in rest if override_key(o).startswith(f"{key}.")]
                    rest = [o for o in rest if o not in own]
                    value = ",".join([value, *own])
                return key, value, ",".join(rest) or "all runs"
    return "", ",".join(overrides) or "default", "all runs"


@dataclass
class Comparison:
    """Per context: IQM and mean with 95% intervals per arm, and each arm's probability of
    improvement over the reference with its interval."""

    evaluation: str
    context: str
    reference: str
    seeds: dict[str, int] = field(default_factory=dict)
    iqm: dict[str, tuple[float, float, float]] = field(default_factory=dict)  # arm -> (point, low, high)
    mean: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    improvement: dict[str, tuple[float, float, float]] = field(default_factory=dict)  # arm -> P(arm > reference)


def compare(
    runs: list[Run],
    evaluation: str,
    metric: str = "success_rate",
    reference: str = REFERENCE,
    reps: int = BOOTSTRAP_REPS,
    seed: int = 0,
) -> list[Comparison]:
    """One :class:`Comparison` per context with at least two arms, on ``metric`` of ``evaluation``."""
    from rliable import library as rly
    from rliable import metrics

    grouped: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    shared = shared_overrides(runs)
    for run in runs:
        if evaluation not in run.evaluations:
            continue
        _, value, context = split_arm(run, shared)
        grouped[context][value].append(float(run.evaluations[evaluation][metric]))
    out = []
    for context, arms in sorted(grouped.items()):
        if len(arms) < 2:
            continue
        scores = {arm: np.asarray(values, dtype=np.float64)[:, None] for arm, values in sorted(arms.items())}
        comparison = Comparison(evaluation, context, reference, {arm: len(s) for arm, s in scores.items()})

        def aggregates(x):
            return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])

        with warnings.catch_warnings():  # arch deprecates the RandomState rliable hands it; the numbers are the same
            warnings.simplefilter("ignore", FutureWarning)
            point, interval = rly.get_interval_estimates(
                scores, aggregates, reps=reps, random_state=np.random.RandomState(seed)
            )
        for arm in scores:
            comparison.iqm[arm] = (float(point[arm][0]), float(interval[arm][0, 0]), float(interval[arm][1, 0]))
            comparison.mean[arm] = (float(point[arm][1]), float(interval[arm][0, 1]), float(interval[arm][1, 1]))
        if reference in scores:
            # rliable names a pair "X,Y"; an arm's own name may hold commas, so the pair is looked up, not split
            named = {f"{arm},{reference}": arm for arm in scores if arm != reference}
            pairs = {pair: (scores[arm], scores[reference]) for pair, arm in named.items()}
            if pairs:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", FutureWarning)
                    p_point, p_interval = rly.get_interval_estimates(
                        pairs, metrics.probability_of_improvement, reps=reps, random_state=np.random.RandomState(seed)
                    )
                for pair, arm in named.items():
                    bounds = np.asarray(p_interval[pair]).reshape(-1)
                    comparison.improvement[arm] = (
                        float(np.asarray(p_point[pair]).reshape(-1)[0]),
                        float(bounds[0]),
                        float(bounds[-1]),
                    )
        out.append(comparison)
    return out


def markdown(comparisons: list[Comparison], metric: str = "success_rate") -> str:
    """One table per context: IQM and mean of ``metric`` in % with 95% CIs, P(arm > reference)."""
    lines = []
    for c in comparisons:
        lines += [
            f"**{c.context}** ({metric}, % over seeds; reference: {c.reference})",
            "",
            "| arm | seeds | IQM [95% CI] | mean [95% CI] | P(arm > reference) [95% CI] |",
            "|---|---|---|---|---|",
        ]
        for arm in c.iqm:
            iqm, mean = c.iqm[arm], c.mean[arm]
            improvement = c.improvement.get(arm)
            if improvement:
                p = f"{improvement[0]:.2f} [{improvement[1]:.2f}, {improvement[2]:.2f}]"
            else:
                p = "reference" if arm == c.reference else f"n/a (no {c.reference} arm here)"
            lines.append(
                f"| {arm} | {c.seeds[arm]} | {100 * iqm[0]:.1f} [{100 * iqm[1]:.1f}, {100 * iqm[2]:.1f}] | "
                f"{100 * mean[0]:.1f} [{100 * mean[1]:.1f}, {100 * mean[2]:.1f}] | {p} |"
            )
        lines.append("")
    return "\n".join(lines)


ROW_HEIGHT = 0.8  # inches per arm in rliable's interval panels (its default)


def interval_figure(c: Comparison):
    """rliable's aggregate-interval panels (IQM, mean) of ``c``, the x label placed a fixed 0.75
    inch below the axes whatever the number of arms (rliable's own is a fraction of the figure's
    height, which on one or two arms lands on the tick labels) and wrapped, never cut."""
    import textwrap

    import matplotlib.pyplot as plt
    from rliable import plot_utils

    arms = list(c.iqm)
    point = {arm: 100 * np.array([c.iqm[arm][0], c.mean[arm][0]]) for arm in arms}
    interval = {arm: 100 * np.array([[c.iqm[arm][1], c.mean[arm][1]], [c.iqm[arm][2], c.mean[arm][2]]]) for arm in arms}
    figure, axes = plot_utils.plot_interval_estimates(
        point,
        interval,
        metric_names=["IQM", "Mean"],
        algorithms=arms,
        xlabel="",
        row_height=ROW_HEIGHT,
        wspace=0.3,  # rliable's 0.11 puts the IQM panel's last tick label against the mean panel's first
    )
    figure.canvas.draw()  # the axes' place after rliable's layout
    bottom = min(ax.get_position().y0 for ax in axes) - 0.75 / (ROW_HEIGHT * len(arms))
    label = textwrap.fill(f"success % ({c.context})", 60)
    figure.text(0.4, bottom, label, ha="center", va="top", fontsize="xx-large")
    plt.setp(axes, xlabel="")
    return figure


def improvement_figure(c: Comparison):
    """rliable's probability-of-improvement panel of ``c``, its context as a wrapped title above
    rliable's "Algorithm X / Algorithm Y" headers (at the default pad it sits on them)."""
    import textwrap

    import matplotlib.pyplot as plt
    from rliable import plot_utils

    # an arm's name may hold commas (an agent's own options): pairs are joined by " vs "
    pairs = {f"{arm} vs {c.reference}": c.improvement[arm][0] for arm in c.improvement}
    bounds = {
        f"{arm} vs {c.reference}": np.array([c.improvement[arm][1], c.improvement[arm][2]]) for arm in c.improvement
    }
    figure, ax = plt.subplots(figsize=(4.5, 0.8 + 0.5 * len(pairs)))
    plot_utils.plot_probability_of_improvement(pairs, bounds, pair_separator=" vs ", ax=ax)
    ax.set_title(textwrap.fill(c.context, 60), fontsize=9, pad=24)
    return figure


def plot(comparisons: list[Comparison], out_dir: Path, prefix: str) -> list[Path]:
    """rliable's own plots per context: aggregate intervals (IQM and mean) and the probability of
    improvement over the reference, as ``<prefix>_intervals_<context>.png`` and ``..._improvement_...``."""
    if not comparisons:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for c in comparisons:
        tag = file_tag(c.context)
        figures = [("intervals", interval_figure(c))]
        if c.improvement:
            figures.append(("improvement", improvement_figure(c)))
        for kind, figure in figures:
            path = out_dir / f"{prefix}_{kind}_{tag}.png"
            figure.savefig(path, dpi=110, bbox_inches="tight")
            plt.close(figure)
            written.append(path)
    return written
