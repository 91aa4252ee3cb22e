"""Discrete curvature and torsion of a finger's chain of segment positions (paper Sec. III-A).

The paper (Eq. 1-2) observes, for every segment of every finger,

    kappa = |v x a| / |v|^3                      (Eq. 1)
    tau   = -(v x a) . a_dot / |v x a|^2         (Eq. 2)

where ``v`` and ``a`` are the first and second numerical derivatives of the ordered segment
positions, taken with a central-difference rule (Eq. 3-4): ``v_i = (p_{i+1} - p_{i-1}) / 2 gamma``
and ``a_i = (v_{i+1} - v_{i-1}) / 2 gamma``.  ``a_dot`` is the same rule applied once more.  We
use ``np.gradient`` semantics exactly: central differences in the interior and first-order
one-sided differences at the two ends (``edge_order=1``), so every point of the chain gets a
value.  The step ``gamma`` is taken as 1; it cancels in Eq. 1-2 (both are homogeneous of
degree 0 in ``gamma``), so the results are those of any uniform step.

Sign convention
---------------
Eq. 2 carries a minus sign relative to the usual Frenet-Serret torsion
``(r' x r'') . r''' / |r' x r''|^2``.  Under it a **right-handed** helix
``(a cos t, a sin t, b t)`` with ``a, b > 0`` (traversed with increasing ``t``, i.e. base→tip
along ``t``) gets **negative** torsion ``tau = -b / (a^2 + b^2)``; a left-handed one gets positive
torsion.  We keep the paper's sign so that observations match the paper's definition.

Degenerate chains
-----------------
Where the chain is locally straight, ``v x a`` vanishes and Eq. 1-2 are 0/0 (torsion) or 0
(curvature).  Each chain is first centred and scaled by its largest ``|v|`` (kappa and tau are
invariant to translation and scale as 1/length, so this is undone exactly afterwards); then,
with ``rtol`` (default :data:`DEGENERACY_RTOL`):

* a point with ``|v x a| <= rtol`` or ``|v| <= rtol`` (in the scaled units) gets
  ``kappa = tau = 0``;
* a point whose ``(v x a) . a_dot`` is below ``rtol * |v x a| * |a_dot|`` (the osculating plane
  does not turn: planar chains) gets ``tau = 0`` exactly instead of rounding noise.

A chain of coincident points gets zeros.  For finite input of physical magnitude (anything
that is not within a few orders of the float64 overflow/underflow limits) the output never holds
NaN or inf and no floating-point warning is raised.

Minimum chain length
--------------------
``np.gradient`` with ``edge_order=1`` needs 2 points per call, so ``N >= 2`` is accepted
(:data:`MIN_POINTS`).  Note that the values are only informative for longer chains: with
``N = 2`` the second derivative is identically zero (kappa = tau = 0 everywhere), with ``N = 3``
``a`` is constant and ``a_dot`` is zero (tau = 0 everywhere); torsion needs ``N >= 4``.  Only
points at least 3 samples away from either end use pure central differences.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DEGENERACY_RTOL", "MIN_POINTS", "curvature_torsion"]

#: Relative tolerance below which ``|v x a|`` (in units of the chain's largest ``|v|``) counts as
#: zero.  Rounding noise is ~1e-16 relative; 1e-9 leaves a wide margin while only zeroing
#: curvatures below ~1e-9 / (sample spacing).
DEGENERACY_RTOL: float = 1e-9

#: Smallest number of points per chain: ``np.gradient(..., edge_order=1)`` needs 2.
MIN_POINTS: int = 2


def _norm(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("...i,...i->...", x, x))


def _gradient(x: np.ndarray) -> np.ndarray:
    """``np.gradient(x, axis=-2)`` (unit step, edge_order=1) without its per-call overhead."""
    g = np.empty_like(x)
    g[..., 1:-1, :] = 0.5 * (x[..., 2:, :] - x[..., :-2, :])
    g[..., 0, :] = x[..., 1, :] - x[..., 0, :]
    g[..., -1, :] = x[..., -1, :] - x[..., -2, :]
    return g


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` over the last axis of 3-vectors, without its per-call overhead."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def curvature_torsion(
    points: np.ndarray, *, rtol: float = DEGENERACY_RTOL
) -> tuple[np.ndarray, np.ndarray]:
    """Return (kappa, tau), each shaped (..., N), of chains ``points`` shaped (..., N, 3) (Eq. 1-4)."""
    rtol = float(rtol)
    if not (np.isfinite(rtol) and rtol >= 0):
        raise ValueError(f"rtol must be a finite number >= 0, got {rtol!r}")
    p = np.asarray(points, dtype=float)
    if p.ndim < 2 or p.shape[-1] != 3:
        raise ValueError(
            f"points must be shaped (..., N, 3) (3D positions ordered base->tip), got shape {p.shape}"
        )
    n = p.shape[-2]
    if n < MIN_POINTS:
        raise ValueError(
            f"points needs at least {MIN_POINTS} positions along axis -2 for np.gradient "
            f"(edge_order=1), got N={n} (shape {p.shape})"
        )
    if not np.all(np.isfinite(p)):
        bad = int(np.size(p) - np.count_nonzero(np.isfinite(p)))
        raise ValueError(f"points must be finite, got {bad} NaN/inf value(s) in shape {p.shape}")

    # Centre and scale each chain: translation does not change kappa/tau and both scale as
    # 1/length, so computing on unit-sized chains avoids overflow/underflow of |v|^3, |v x a|^2.
    p = p - p.mean(axis=-2, keepdims=True)
    v = _gradient(p)
    length = np.max(_norm(v), axis=-1)  # (...,); 0 for a chain of coincident points
    has_length = (length > 0)[..., None]
    safe_length = np.where(length > 0, length, 1.0)[..., None]
    v = v / safe_length[..., None]  # derivatives are linear, so a and a_dot follow the scaling
    a = _gradient(v)
    a_dot = _gradient(a)

    cross = _cross(v, a)
    cross_norm = _norm(cross)
    v_norm = _norm(v)
    ok = has_length & (cross_norm > rtol) & (v_norm > rtol)

    kappa = np.zeros(cross_norm.shape)
    np.divide(cross_norm, v_norm**3, out=kappa, where=ok)

    triple = np.einsum("...i,...i->...", cross, a_dot)
    turning = np.abs(triple) > rtol * cross_norm * _norm(a_dot)
    tau = np.zeros(cross_norm.shape)
    np.divide(-triple, cross_norm**2, out=tau, where=ok & turning)

    return kappa / safe_length, tau / safe_length
