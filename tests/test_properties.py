"""Property-based invariants of kinematics, sensor and binning (hypothesis)."""

import math

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from failsafe_nav.sim.kinematics import unicycle_step, wrap_angle
from failsafe_nav.sim.sensor import observe_landmarks
from failsafe_nav.transforms.binning import bin_landmarks

coordinate = st.floats(-1e3, 1e3, allow_nan=False, width=32)
angle = st.floats(-1e3, 1e3, allow_nan=False, width=32)
SETTINGS = settings(max_examples=200, deadline=None)


def angles_in_range(a: torch.Tensor) -> bool:
    return bool(((a >= -math.pi) & (a < math.pi)).all())


@SETTINGS
@given(arrays(np.float32, st.integers(1, 64), elements=st.floats(-1e4, 1e4, allow_nan=False, width=32)))
def test_wrap_angle_lands_in_range_and_keeps_the_direction(values):
    a = torch.from_numpy(values)
    wrapped = wrap_angle(a)
    assert angles_in_range(wrapped)
    a64 = a.double()
    torch.testing.assert_close(torch.cos(wrapped.double()), torch.cos(a64), atol=2e-3, rtol=0)
    torch.testing.assert_close(torch.sin(wrapped.double()), torch.sin(a64), atol=2e-3, rtol=0)


@SETTINGS
@given(
    x=coordinate,
    y=coordinate,
    heading=angle,
    v=st.floats(-3, 3, width=32),
    w=st.floats(-10, 10, width=32),
    dt=st.floats(0.125, 1.0, width=32),
)
def test_unicycle_moves_at_most_v_dt_and_wraps_heading(x, y, heading, v, w, dt):
    pose = torch.tensor([[x, y, heading]])
    out = unicycle_step(pose, torch.tensor([v]), torch.tensor([w]), dt)
    assert torch.isfinite(out).all()
    assert angles_in_range(out[:, 2])
    moved = torch.linalg.vector_norm(out[0, :2].double() - pose[0, :2].double())
    # float32 rounding of x and y themselves: one ulp of the coordinates
    assert moved <= abs(v) * dt + 1e-6 * (abs(x) + abs(y)) + 1e-6


scans = st.integers(1, 6).flatmap(
    lambda b: st.integers(1, 12).flatmap(
        lambda n: st.tuples(
            arrays(np.float32, (b, 3), elements=st.floats(-20, 20, width=32)),
            arrays(np.float32, (b, n, 2), elements=st.floats(-20, 20, width=32)),
            arrays(np.bool_, (b, n)),
        )
    )
)


@SETTINGS
@given(scan=scans, sensor_range=st.floats(0.25, 30, width=32), noisy=st.booleans(), n_bins=st.integers(1, 72))
def test_sensor_and_binning_invariants(scan, sensor_range, noisy, n_bins):
    pose, landmarks, mask = (torch.from_numpy(a) for a in scan)
    pose[:, 2] = wrap_angle(pose[:, 2])
    std = (0.05, 0.02) if noisy else (0.0, 0.0)
    z = observe_landmarks(pose, landmarks, mask, sensor_range, *std, torch.Generator().manual_seed(0))
    assert torch.equal(z.visible, mask & (z.true_range <= sensor_range))
    assert angles_in_range(z.bearing)
    assert (z.range >= 0).all() and (z.range[~z.visible] == 0).all() and (z.bearing[~z.visible] == 0).all()

    nearest, counts = bin_landmarks(z.range, z.bearing, z.visible, n_bins, sensor_range)
    assert torch.equal(counts.sum(-1), z.visible.sum(-1).float())
    assert ((nearest >= 0) & (nearest <= sensor_range)).all()
    assert (nearest[counts == 0] == sensor_range).all()
    assert torch.isfinite(nearest).all() and torch.isfinite(counts).all()
    seen = z.visible.any(-1)
    if seen.any():  # the nearest reading overall is the smallest bin
        closest = torch.where(z.visible, z.range.clamp_max(sensor_range), torch.tensor(sensor_range)).amin(-1)
        torch.testing.assert_close(nearest.amin(-1)[seen], closest[seen])
