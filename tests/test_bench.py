"""The benchmark's paired chain-over-bare figure (issue 19's ratio), at a toy size."""

import pytest

from failsafe_nav.tools.bench import chain_over_bare


@pytest.mark.parametrize("resets", [False, True])
def test_chain_over_bare_measures_both_and_reports_their_ratio(cfg, resets):
    figures = chain_over_bare(cfg, batch=8, steps=3, resets=resets, rounds=1)
    assert figures["chain_steps_per_s"] > 0 and figures["bare_steps_per_s"] > 0
    assert figures["ratio"] == figures["chain_steps_per_s"] / figures["bare_steps_per_s"]
