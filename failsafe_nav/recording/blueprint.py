"""The layout a recording opens with: the map large, time series and the event log beside it."""

from __future__ import annotations

import rerun.blueprint as rrb


def default_blueprint(particles: bool = True) -> rrb.Blueprint:
    """The layout; the effective-sample-size panel only where the localiser keeps ``particles``
    (under EKF-SLAM or the true pose it would stay empty)."""
    panels = [
        rrb.TimeSeriesView(origin="/metrics/localisation", name="localisation error and spread (m)"),
        rrb.TimeSeriesView(origin="/metrics/consistency", name="position NEES and its 95% bound (5.99)"),
        *([rrb.TimeSeriesView(origin="/metrics/filter", name="effective sample size")] if particles else []),
        rrb.TimeSeriesView(origin="/metrics/reward", name="reward"),
        rrb.TextLogView(origin="/events", name="events"),
    ]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="/world", name="map (blue: truth, red: estimate and its 95% ellipse)"),
            rrb.Vertical(*panels, row_shares=[3, *[2] * (len(panels) - 1)]),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(state="expanded"),
        collapse_panels=True,
    )
