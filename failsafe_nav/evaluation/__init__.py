"""Evaluation: seeded episodes and their metrics."""

from failsafe_nav.evaluation.episodes import (
    OUTCOMES,
    classify,
    evaluate_policy,
    format_nees,
    nees_statistics,
    position_nees,
    run_episodes,
    summarise,
    wilson_interval,
)

__all__ = [
    "OUTCOMES",
    "classify",
    "evaluate_policy",
    "format_nees",
    "nees_statistics",
    "position_nees",
    "run_episodes",
    "summarise",
    "wilson_interval",
]
