"""The belief's arrival probability P(|x - g| < r), x ~ N(g + offset, Sigma), against references."""

import math

import numpy as np
import pytest
import torch
from scipy.stats import norm

from failsafe_nav.transforms.arrival import arrival_probability, is_positive_semidefinite

RADIUS = 0.5


def covariance(major: float, eccentricity: float, angle: float) -> torch.Tensor:
    """(2, 2) float64 with stds ``major`` and ``eccentricity * major`` m, major axis at ``angle`` rad."""
    rotation = torch.tensor(
        [[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]], dtype=torch.float64
    )
    return (
        rotation @ torch.diag(torch.tensor([major**2, (eccentricity * major) ** 2], dtype=torch.float64)) @ rotation.T
    )


def offset(distance: float, bearing: float = 0.3) -> torch.Tensor:
    return torch.tensor([distance * math.cos(bearing), distance * math.sin(bearing)], dtype=torch.float64)


def polar_reference(offset: np.ndarray, cov: np.ndarray, radius: float, n: int = 1500) -> float:
    """Midpoint rule in polar coordinates round the goal on an n x n grid (full-rank covariances)."""
    rho = (np.arange(n) + 0.5) * radius / n
    theta = (np.arange(n) + 0.5) * 2 * np.pi / n
    x = rho[:, None] * np.cos(theta)[None] - offset[0]
    y = rho[:, None] * np.sin(theta)[None] - offset[1]
    inv = np.linalg.inv(cov)
    quad = inv[0, 0] * x * x + 2 * inv[0, 1] * x * y + inv[1, 1] * y * y
    density = np.exp(-0.5 * quad) / (2 * np.pi * np.sqrt(np.linalg.det(cov)))
    return float((density * rho[:, None]).sum() * (radius / n) * (2 * np.pi / n))


GRID = [
    (d, sigma, ecc, angle)
    for d in (0.0, 0.2, 0.45, 0.499, 0.501, 0.6, 1.0)
    for sigma in (0.05, 0.25, 0.36, 1.0)
    for ecc in (1.0, 0.5, 0.2)
    for angle in (0.0, 1.1)
]


@pytest.mark.slow
def test_matches_a_fine_polar_quadrature_over_distances_spreads_and_eccentricities():
    offsets = torch.stack([offset(d) for d, *_ in GRID])
    covs = torch.stack([covariance(s, e, a) for _, s, e, a in GRID])
    p = arrival_probability(offsets, covs, RADIUS)
    reference = torch.tensor([polar_reference(o.numpy(), c.numpy(), RADIUS) for o, c in zip(offsets, covs)])
    worst = int((p - reference).abs().argmax())
    assert (p - reference).abs().max() < 2e-4, GRID[worst]


def test_matches_monte_carlo_to_1e3():
    gen = torch.Generator().manual_seed(0)
    cases = [
        (0.1, 0.36, 1.0, 0.0),
        (0.3, 0.25, 0.3, 0.7),
        (0.5, 0.2, 0.1, 1.5),
        (0.7, 0.4, 0.6, 0.2),
        (0.0, 1.5, 0.05, 0.4),
    ]
    draws = 2_000_000
    for d, sigma, ecc, angle in cases:
        cov = covariance(sigma, ecc, angle)
        mean = offset(d)
        samples = torch.randn(draws, 2, generator=gen, dtype=torch.float64) @ torch.linalg.cholesky(cov).T + mean
        mc = float((samples.norm(dim=-1) < RADIUS).double().mean())
        p = float(arrival_probability(mean[None], cov[None], RADIUS))
        # the Monte Carlo estimate's own std is <= 3.5e-4 at 2e6 draws
        assert abs(p - mc) < 1e-3, (d, sigma, ecc, angle, p, mc)


def test_closed_forms_isotropic_centred_rank_one_and_zero():
    # isotropic, centred on the goal: 1 - exp(-r^2 / (2 sigma^2))
    sigmas = torch.tensor([1e-4, 0.05, 0.25, 0.36, 3.0], dtype=torch.float64)
    covs = torch.diag_embed(sigmas[:, None].square().expand(5, 2))
    p = arrival_probability(torch.zeros(5, 2, dtype=torch.float64), covs, RADIUS)
    torch.testing.assert_close(p, -torch.expm1(-(RADIUS**2) / (2 * sigmas.square())), atol=1e-9, rtol=0)
    # rank one (a belief flat across its minor axis): a one-dimensional Gaussian over the chord
    for d, sigma, angle in ((0.1, 0.6, 0.7), (0.501, 0.36, 0.0), (0.45, 0.01, 0.3), (0.2, 2.0, 1.2)):
        m1, m2 = d * math.cos(0.3 - angle), d * math.sin(0.3 - angle)
        half = math.sqrt(max(RADIUS**2 - m2 * m2, 0.0))
        exact = norm.cdf((half - m1) / sigma) - norm.cdf((-half - m1) / sigma)
        p = float(arrival_probability(offset(d)[None], covariance(sigma, 0.0, angle)[None], RADIUS))
        assert p == pytest.approx(exact, abs=1e-9), (d, sigma, angle)
    # zero covariance: the paper's test, the believed distance below the radius
    p = arrival_probability(
        torch.stack([offset(0.49), offset(0.51)]), torch.zeros(2, 2, 2, dtype=torch.float64), RADIUS
    )
    assert p.tolist() == [1.0, 0.0]
    # far from the goal, or a very wide belief: nothing or almost nothing
    p = arrival_probability(
        torch.stack([offset(5.0), offset(0.0)]), torch.stack([covariance(0.2, 1, 0), covariance(20.0, 1, 0)]), RADIUS
    )
    assert float(p[0]) < 1e-12 and float(p[1]) == pytest.approx(-math.expm1(-(RADIUS**2) / (2 * 400.0)), abs=1e-9)


def test_batched_float32_on_a_three_by_three_pose_covariance_and_a_vanishing_minor_axis():
    cov3 = torch.zeros(3, 3, 3)
    cov3[:, :2, :2] = torch.stack(
        [covariance(0.3, 1e-6, 0.4), covariance(0.3, 1.0, 0.0), covariance(1e-7, 1.0, 0.0)]
    ).float()
    cov3[:, 2, 2] = 0.05
    offsets = torch.tensor([[0.2, 0.1], [0.2, 0.1], [0.2, 0.1]])
    p = arrival_probability(offsets, cov3, RADIUS)
    assert p.dtype == torch.float32 and p.shape == (3,)
    reference = arrival_probability(offsets.double(), cov3[:, :2, :2].double(), RADIUS)
    torch.testing.assert_close(p.double(), reference, atol=1e-6, rtol=0)
    assert float(p[2]) == 1.0  # a belief of 1e-7 m at 0.22 m from the goal is the point itself


def test_not_positive_semidefinite_gives_nan():
    bad = torch.tensor([[[0.04, 0.0], [0.0, -0.01]], [[0.01, 0.02], [0.02, 0.01]], [[0.01, 0.0], [0.001, 0.01]]])
    good = torch.tensor([[[0.04, 0.0], [0.0, 0.0]]])
    covs = torch.cat([bad, good])
    assert is_positive_semidefinite(covs).tolist() == [False, False, False, True]
    p = arrival_probability(torch.zeros(4, 2), covs, RADIUS)
    assert torch.isnan(p[:3]).all() and 0.0 < float(p[3]) <= 1.0
