"""NaN and Inf kept out of the estimate: the localisers' inputs checked at a reset and watched on the
device every step (:class:`FiniteGuard`), raised in one line naming the key, the env rows and the
cause where a read happens anyway."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

NUMERIC_INPUTS = ("odometry", "landmark_range", "landmark_bearing")


class NonFiniteInputError(ValueError):
    """NaN or Inf arrived in the localiser's inputs; it is never passed on to the estimate."""


INPUT_CAUSE = "the simulator or a transform before the localiser produced it"


def check_finite(tensordict: TensorDictBase, keys, where: str, cause: str = INPUT_CAUSE) -> None:
    """Raise :class:`NonFiniteInputError` naming the key and the env rows that hold NaN or Inf.

    The common case costs one sync: NaN and Inf survive a sum, so only a non-finite total of all
    inputs triggers the search for the culprit.
    """
    values = [tensordict.get(key) for key in keys]
    if bool(torch.isfinite(sum(value.sum() for value in values))):
        return
    for key, value in zip(keys, values):
        finite = torch.isfinite(value)
        if not bool(finite.all()):
            rows = (~finite).reshape(value.shape[0], -1).any(-1).nonzero().squeeze(-1).tolist()
            raise NonFiniteInputError(
                f"{where}: '{key}' holds NaN or Inf in env row(s) {rows[:8]}{' ...' if len(rows) > 8 else ''}; {cause}"
            )


OUTPUT_CAUSE = "the localiser's own arithmetic produced it (check its noise settings)"


class FiniteGuard:
    """Watches tensors for NaN and Inf without reading them back every step.

    :meth:`note` adds, on the device, each watched key's per-row sum to a running total: NaN and
    Inf survive every later sum, so a non-finite total marks the rows of that key that held one
    since the last check (rows never mix). :meth:`raise_if_any` (one host read) raises
    :class:`NonFiniteInputError` naming the first such key in watch order, its rows and the cause,
    and restarts the totals. Call it where a read happens anyway: at a reset, and before a
    collected batch reaches the replay buffer."""

    def __init__(self, where: str, causes: dict[str, str]):
        self.where, self.causes = where, dict(causes)  # key -> cause, in the order keys are reported
        self.totals: torch.Tensor | None = None  # (keys, B): running per-row sums since the last check

    def note(self, tensordict: TensorDictBase) -> None:
        """Add each watched key's per-row sum to the totals: two batched ops beyond the sums, no read."""
        batch = tensordict.batch_size[0]
        sums = torch.stack([tensordict.get(key).reshape(batch, -1).sum(-1, dtype=torch.float32) for key in self.causes])
        if self.totals is None or self.totals.shape != sums.shape or self.totals.device != sums.device:
            self.totals = sums
        else:
            self.totals.add_(sums)

    def raise_if_any(self) -> None:
        if self.totals is None:
            return
        bad = ~torch.isfinite(self.totals)  # (keys, B)
        if not bool(bad.any()):
            self.totals.zero_()  # a bounded total: finite sums cannot grow into a false alarm
            return
        i = int(bad.any(-1).nonzero()[0])
        key = list(self.causes)[i]
        rows = bad[i].nonzero().squeeze(-1).tolist()
        self.totals = None
        raise NonFiniteInputError(
            f"{self.where}: '{key}' holds NaN or Inf in env row(s) {rows[:8]}{' ...' if len(rows) > 8 else ''}; "
            f"{self.causes[key]}"
        )
