"""The host-read counter, and the bound on host reads per steady-state chain step."""

import pytest
import torch

from failsafe_nav import load_config
from failsafe_nav.tools.host_reads import chain_host_reads, count_host_reads


def reads_on_purpose(x: torch.Tensor, mask: torch.Tensor) -> None:
    x.item()
    bool(x > 0)
    x.tolist()
    x[mask]
    torch.nonzero(mask)
    mask.nonzero()
    torch.where(mask)
    int(x)


def test_the_counter_counts_each_reading_call_by_its_calling_module():
    x, mask = torch.tensor([2.0]), torch.tensor([True])
    with count_host_reads() as counts:
        reads_on_purpose(x, mask)
        y = x * 3 + torch.where(mask, 1.0, 0.0)  # tensor work that reads nothing
        _ = y[torch.tensor([0])], y[1:]  # nor does an integer or slice index
    assert counts == {__name__: 8}
    assert counts.from_package("tests") == 8 and counts.from_package("failsafe_nav") == 0
    x.item()  # outside the block: no longer counted, the methods are restored
    assert counts == {__name__: 8} and torch.Tensor.item.__name__ == "item"


@pytest.mark.parametrize(
    "overrides, bound",
    [
        (["localiser=ground_truth"], 0),
        (["localiser=dead_reckoning"], 0),
        (["localiser=ekf_slam"], 1),
        (["localiser=ekf_slam", "localiser.association=nearest"], 1),
        (["localiser=particle_filter", "localiser.sync_free=true"], 1),
        (["localiser=particle_filter", "localiser.proposal=fastslam1", "localiser.sync_free=true"], 1),
    ],
)
def test_a_steady_state_chain_step_reads_the_host_at_most_the_bound(overrides, bound):
    counts = chain_host_reads(load_config(overrides), batch=32, steps=10)
    assert counts.from_package("failsafe_nav") == bound, dict(counts)
