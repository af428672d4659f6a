"""Evaluation: seeded episodes and their metrics."""

from failsafe_nav.evaluation.episodes import (
    OUTCOME_RATES,
    OUTCOMES,
    classify,
    evaluate_policy,
    format_nees,
    format_rates,
    nees_statistics,
    position_nees,
    run_episodes,
    summarise,
    wilson_interval,
)

__all__ = [
    "OUTCOME_RATES",
    "OUTCOMES",
    "classify",
    "evaluate_policy",
    "format_nees",
    "format_rates",
    "nees_statistics",
    "position_nees",
    "run_episodes",
    "summarise",
    "wilson_interval",
]
