"""Tests of multifinger.geometry.curvature_torsion against analytic curves (paper Eq. 1-4).

Discretisation notes used for the tolerances:
* Only points >= 3 samples from either end use pure central differences for v, a and a_dot
  (a[1] already uses the one-sided v[0]); tight checks use ``INTERIOR = slice(3, -3)``.
* For a sinusoid sampled with step h, the repeated central difference multiplies the k-th
  derivative by (sin h / h)^k, a relative error of about k h^2 / 6; with h <= 0.01 that is
  < 1e-4, so 1e-3 relative is a safe bound for helix/circle values.
* Central differences of a quadratic are exact, so the parabola matches to rounding.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from multifinger.geometry import MIN_POINTS, curvature_torsion

INTERIOR = slice(3, -3)


def _helix(a: float, b: float, t: np.ndarray) -> np.ndarray:
    return np.stack([a * np.cos(t), a * np.sin(t), b * t], axis=-1)


def _reference(points: np.ndarray, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """Straight transcription of Eq. 1-4 with an explicit step gamma (no degeneracy handling)."""
    v = np.gradient(points, gamma, axis=-2)
    a = np.gradient(v, gamma, axis=-2)
    a_dot = np.gradient(a, gamma, axis=-2)
    c = np.cross(v, a)
    kappa = np.linalg.norm(c, axis=-1) / np.linalg.norm(v, axis=-1) ** 3
    tau = -np.sum(c * a_dot, axis=-1) / np.sum(c * c, axis=-1)
    return kappa, tau


def test_circle_interior_curvature_and_zero_torsion() -> None:
    radius = 0.07
    t = np.arange(0.0, 1.5, 0.005)  # 300 samples, h = 0.005 rad
    pts = np.stack([radius * np.cos(t), radius * np.sin(t), np.zeros_like(t)], axis=-1)
    pts = pts + np.array([0.3, -0.2, 0.9])  # an off-origin position, as in world coordinates
    kappa, tau = curvature_torsion(pts)
    assert kappa.shape == tau.shape == (t.size,)
    np.testing.assert_allclose(kappa[INTERIOR], 1.0 / radius, rtol=1e-4)
    assert np.all(np.abs(tau) < 1e-9)  # planar: exactly zero by the planarity tolerance


def test_helix_magnitude_and_paper_sign() -> None:
    # Right-handed helix r(t) = (a cos t, a sin t, b t), a, b > 0.  By hand:
    #   r'   = (-a sin t,  a cos t, b)
    #   r''  = (-a cos t, -a sin t, 0)
    #   r''' = ( a sin t, -a cos t, 0)
    #   r' x r'' = (a b sin t, -a b cos t, a^2),   |r' x r''|^2 = a^2 (a^2 + b^2)
    #   (r' x r'') . r''' = a^2 b sin^2 t + a^2 b cos^2 t = a^2 b
    # Usual Frenet torsion: +b / (a^2 + b^2).  Paper Eq. 2 has a leading minus sign, so
    # tau_paper = -b / (a^2 + b^2) < 0 for a right-handed helix; kappa = a / (a^2 + b^2).
    a, b = 0.05, 0.02
    t = np.arange(0.0, 4.0, 0.01)
    kappa, tau = curvature_torsion(_helix(a, b, t))
    denom = a * a + b * b
    np.testing.assert_allclose(kappa[INTERIOR], a / denom, rtol=1e-3)
    np.testing.assert_allclose(tau[INTERIOR], -b / denom, rtol=1e-3)
    assert np.all(tau < 0)  # the sign holds at every point, ends included

    # Left-handed helix (mirror z): the paper's torsion turns positive, curvature unchanged.
    mirrored = _helix(a, b, t) * np.array([1.0, 1.0, -1.0])
    kappa_m, tau_m = curvature_torsion(mirrored)
    np.testing.assert_allclose(kappa_m, kappa, rtol=1e-12)
    np.testing.assert_allclose(tau_m, -tau, rtol=1e-12)


def test_reversing_the_chain_keeps_torsion_sign() -> None:
    # Torsion is a property of the curve's handedness, not of the direction of traversal.
    t = np.arange(0.0, 3.0, 0.01)
    pts = _helix(1.0, 0.5, t)
    kappa, tau = curvature_torsion(pts)
    kappa_r, tau_r = curvature_torsion(pts[::-1])
    np.testing.assert_allclose(kappa_r[::-1], kappa, rtol=1e-10)
    np.testing.assert_allclose(tau_r[::-1], tau, rtol=1e-10)


def test_parabola_matches_analytic_curvature() -> None:
    c = -3.0
    x = np.linspace(-0.4, 0.6, 101)
    pts = np.stack([x, c * x * x, np.zeros_like(x)], axis=-1)
    kappa, tau = curvature_torsion(pts)
    expected = 2 * abs(c) / (1 + (2 * c * x) ** 2) ** 1.5
    # v and a are exact for a quadratic from index 2 on; a_dot from index 3 on.
    np.testing.assert_allclose(kappa[2:-2], expected[2:-2], rtol=1e-9)
    assert np.all(tau == 0.0)


def test_step_cancels() -> None:
    # The implementation uses gamma = 1; Eq. 1-4 with any other uniform gamma give the same values.
    rng = np.random.default_rng(0)
    pts = np.cumsum(rng.normal(size=(12, 3)), axis=0)  # a generic (non-planar) chain
    kappa, tau = curvature_torsion(pts)
    for gamma in (1e-3, 0.37, 1.0, 42.0):
        ref_kappa, ref_tau = _reference(pts, gamma)
        np.testing.assert_allclose(kappa, ref_kappa, rtol=1e-9)
        np.testing.assert_allclose(tau, ref_tau, rtol=1e-9)


def test_sampling_density_does_not_bias_helix() -> None:
    # Denser or coarser uniform sampling of the same helix approximates the same analytic values.
    a, b = 1.0, 0.3
    denom = a * a + b * b
    for h in (0.002, 0.01):
        kappa, tau = curvature_torsion(_helix(a, b, np.arange(0.0, 2.0, h)))
        np.testing.assert_allclose(kappa[INTERIOR], a / denom, rtol=1e-3)
        np.testing.assert_allclose(tau[INTERIOR], -b / denom, rtol=1e-3)


@pytest.mark.parametrize("scale", [1e-3, 0.5, 7.0, 1e3])
def test_scaling_curve_scales_kappa_and_tau_inversely(scale: float) -> None:
    pts = _helix(0.04, 0.01, np.arange(0.0, 2.0, 0.05))
    kappa, tau = curvature_torsion(pts)
    kappa_s, tau_s = curvature_torsion(scale * pts)
    np.testing.assert_allclose(kappa_s, kappa / scale, rtol=1e-9)
    np.testing.assert_allclose(tau_s, tau / scale, rtol=1e-9)


def test_rigid_motion_invariance() -> None:
    rng = np.random.default_rng(1)
    pts = np.cumsum(rng.normal(size=(9, 3)), axis=0)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1  # a proper rotation: handedness (torsion sign) is preserved
    moved = pts @ q.T + np.array([10.0, -4.0, 2.5])
    kappa, tau = curvature_torsion(pts)
    kappa_m, tau_m = curvature_torsion(moved)
    np.testing.assert_allclose(kappa_m, kappa, rtol=1e-9)
    np.testing.assert_allclose(tau_m, tau, rtol=1e-9)


@pytest.mark.parametrize(
    "pts",
    [
        np.outer(np.arange(10.0), [0.3, -0.2, 0.5]) + [1.0, 2.0, 3.0],  # uniform spacing
        np.outer(np.array([0, 0.1, 0.15, 0.4, 0.41, 0.9, 1.3]), [1.0, 2.0, -1.0]) + 0.7,  # uneven
        np.outer(np.arange(2.0), [0.0, 0.0, 1.0]),  # N = 2
        np.tile([0.2, 0.3, 0.4], (6, 1)),  # coincident points
        np.zeros((4, 3)),
    ],
    ids=["uniform", "uneven", "two-points", "coincident", "all-zero"],
)
def test_straight_or_degenerate_chain_gives_exact_zeros_without_warnings(pts: np.ndarray) -> None:
    with warnings.catch_warnings(), np.errstate(all="raise"):
        warnings.simplefilter("error")
        kappa, tau = curvature_torsion(pts)
    assert kappa.shape == tau.shape == (pts.shape[0],)
    assert np.all(kappa == 0.0) and np.all(tau == 0.0)


def test_short_chains_follow_gradient_semantics() -> None:
    # N = 3: a is constant and a_dot is zero, so tau = 0; kappa follows Eq. 1 with np.gradient.
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.5]])
    kappa, tau = curvature_torsion(pts)
    ref_kappa, _ = _reference(pts, 1.0)
    np.testing.assert_allclose(kappa, ref_kappa, rtol=1e-12)
    assert np.all(kappa > 0) and np.all(tau == 0.0)
    # N = 4 already carries torsion for a non-planar chain.
    pts4 = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 1.0, 1.0]])
    _, tau4 = curvature_torsion(pts4)
    assert np.any(tau4 != 0.0) and np.all(np.isfinite(tau4))


def test_batched_equals_loop() -> None:
    rng = np.random.default_rng(2)
    batch = np.cumsum(rng.normal(size=(2, 4, 7, 3)), axis=-2)
    batch[0, 1] = np.outer(np.arange(7.0), [1.0, 0.0, 0.0])  # one straight chain in the batch
    batch[1, 2] = 5.0  # one coincident chain
    kappa, tau = curvature_torsion(batch)
    assert kappa.shape == tau.shape == (2, 4, 7)
    for i in range(2):
        for j in range(4):
            k_ij, t_ij = curvature_torsion(batch[i, j])
            np.testing.assert_array_equal(kappa[i, j], k_ij)
            np.testing.assert_array_equal(tau[i, j], t_ij)
    assert np.all(kappa[0, 1] == 0) and np.all(kappa[1, 2] == 0)


def test_accepts_lists() -> None:
    kappa, tau = curvature_torsion([[0, 0, 0], [1, 0, 0], [2, 1, 0], [2, 2, 1]])
    assert kappa.shape == (4,) and tau.dtype == np.float64


@pytest.mark.parametrize(
    ("pts", "match"),
    [
        (np.zeros((5, 2)), r"\(\.\.\., N, 3\).*\(5, 2\)"),
        (np.zeros(3), r"\(\.\.\., N, 3\).*\(3,\)"),
        (np.zeros((2, 5, 4)), r"\(2, 5, 4\)"),
        (np.zeros((1, 3)), rf"at least {MIN_POINTS}.*N=1"),
        (np.zeros((4, 0, 3)), r"N=0"),
    ],
)
def test_shape_errors(pts: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        curvature_torsion(pts)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_rejected(bad: float) -> None:
    pts = np.zeros((3, 5, 3))
    pts[1, 2, 0] = bad
    with pytest.raises(ValueError, match=r"finite.*1 NaN/inf.*\(3, 5, 3\)"):
        curvature_torsion(pts)


@pytest.mark.parametrize("rtol", [-1.0, np.nan, np.inf])
def test_bad_rtol_rejected(rtol: float) -> None:
    with pytest.raises(ValueError, match="rtol"):
        curvature_torsion(np.zeros((4, 3)), rtol=rtol)


def test_private_gradient_and_cross_equal_numpy():
    from multifinger.geometry import _cross, _gradient

    rng = np.random.default_rng(7)
    for shape in [(2, 3), (4, 10, 3), (2, 5, 7, 3)]:
        x, y = rng.normal(size=shape), rng.normal(size=shape)
        assert np.allclose(_gradient(x), np.gradient(x, axis=-2), rtol=0, atol=1e-15)
        assert np.allclose(_cross(x, y), np.cross(x, y), rtol=0, atol=1e-15)
