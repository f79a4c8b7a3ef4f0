"""SplineBasis: the clamped uniform B-spline basis, its time derivatives and the
Gauss–Legendre nodes on the knot spans.

Tolerances: the basis values are O(1), and the derivatives O(1/Δ^ν) with Δ = tf/spans
the knot spacing; comparisons are relative to those magnitudes. Pure identities
(partition of unity, exact quadrature) hold to a few ulps, so they get 1e-12.
"""

from __future__ import annotations

import numpy as np
import pytest

from motionopt.spline import SplineBasis, spline_basis

CASES = [  # (m, degree, tf, quadrature)
    (9, 3, 1.0, 10),
    (9, 3, 2.5, 4),
    (7, 2, 1.5, 3),
    (10, 4, 0.8, 5),
    (12, 5, 3.0, 6),
    (5, 1, 1.0, 2),
]


def _ids(case):
    m, d, tf, q = case
    return f"m{m}-d{d}-tf{tf}-q{q}"


@pytest.fixture(params=CASES, ids=_ids)
def basis(request) -> SplineBasis:
    return SplineBasis(*request.param)


def _interior(b: SplineBasis) -> np.ndarray:
    return np.linspace(0.0, b.tf, b.spans + 1)


def _random_times(b: SplineBasis, n: int, seed: int, margin: float = 0.0) -> np.ndarray:
    """n times in (0, tf), each at least ``margin`` away from every knot."""
    rng = np.random.default_rng(seed)
    knots = _interior(b)
    t = rng.uniform(0.0, b.tf, 20 * n)
    dist = np.min(np.abs(t[:, None] - knots[None, :]), axis=1)
    t = t[dist > margin][:n]
    assert t.size == n
    return t


def test_knot_vector_is_clamped_and_uniform(basis):
    b = basis
    d = b.degree
    assert b.knots.shape == (b.m + d + 1,)
    np.testing.assert_array_equal(b.knots[: d + 1], 0.0)
    np.testing.assert_array_equal(b.knots[-(d + 1) :], b.tf)
    # uniform interior spacing tf / spans (linspace: equal to a few ulps)
    np.testing.assert_allclose(np.diff(b.knots[d : b.m + 1]), b.tf / b.spans, rtol=1e-12)


def test_partition_of_unity(basis):
    b = basis
    t = np.concatenate((b.nodes, _random_times(b, 50, seed=1), [0.0, b.tf], _interior(b)))
    B, dB, ddB = b.evaluate(t)
    # Σ_i B_i(t) = 1 exactly in theory; rounding of a sum of ≤ d+1 O(1) terms → 1e-12.
    np.testing.assert_allclose(B.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    # hence its derivatives sum to 0; terms are O(1/Δ^ν), so the atol scales with that.
    delta = b.tf / b.spans
    np.testing.assert_allclose(dB.sum(axis=1), 0.0, atol=1e-10 / delta)
    np.testing.assert_allclose(ddB.sum(axis=1), 0.0, atol=1e-10 / delta**2)
    # B is a convex combination: every basis function lies in [0, 1].
    assert B.min() >= -1e-14 and B.max() <= 1 + 1e-14
    # the node matrices are the evaluations at the nodes
    B_n, dB_n, ddB_n = b.evaluate(b.nodes)
    np.testing.assert_array_equal(b.B, B_n)
    np.testing.assert_array_equal(b.dB, dB_n)
    np.testing.assert_array_equal(b.ddB, ddB_n)


def test_derivatives_match_finite_differences_in_time(basis):
    b = basis
    h = 1e-6 * b.tf
    # stay 10 h away from the knots, where the highest derivative may jump
    t = _random_times(b, 40, seed=2, margin=10 * h)
    B_p, dB_p, _ = b.evaluate(t + h)
    B_m, dB_m, _ = b.evaluate(t - h)
    _, dB, ddB = b.evaluate(t)
    delta = b.tf / b.spans
    # Central differences: truncation h²/6·|f'''| ≲ h²/Δ³ and rounding eps·|f|/h.
    # For dB: |B| ≤ 1 → rounding ~1e-16/h ≈ 1e-10/tf, truncation ~1e-12·tf²/Δ³ ≤ 1e-8 here;
    # relative to |dB| ~ 1/Δ we allow 1e-6.
    np.testing.assert_allclose((B_p - B_m) / (2 * h), dB, rtol=0, atol=1e-6 / delta)
    # For ddB from dB: |dB| ~ 1/Δ, so the rounding is ~1e-10/(Δ tf); relative to |ddB| ~ 1/Δ² we allow 1e-5.
    np.testing.assert_allclose((dB_p - dB_m) / (2 * h), ddB, rtol=0, atol=1e-5 / delta**2)
    if b.degree >= 2:
        # not vacuous: derivatives are really there
        assert np.abs(ddB).max() > 1.0 / delta
    if b.degree == 1:
        np.testing.assert_array_equal(ddB, 0.0)


def test_clamped_end_values(basis):
    b = basis
    B, dB, _ = b.evaluate(np.array([0.0, b.tf]))
    e0 = np.zeros(b.m)
    e0[0] = 1.0
    elast = np.zeros(b.m)
    elast[-1] = 1.0
    # clamped: B(0) = e_0 and B(tf) = e_{m-1} (the curve interpolates the end control points)
    np.testing.assert_allclose(B[0], e0, atol=1e-14)
    np.testing.assert_allclose(B[1], elast, atol=1e-14)
    # and the end tangent uses only the first / last two control points: ±d/Δ
    delta = b.tf / b.spans
    k = b.degree / delta
    np.testing.assert_allclose(dB[0, :2], [-k, k], rtol=1e-12)
    np.testing.assert_allclose(dB[1, -2:], [-k, k], rtol=1e-12)
    np.testing.assert_allclose(dB[0, 2:], 0.0, atol=1e-12 * k)
    np.testing.assert_allclose(dB[1, :-2], 0.0, atol=1e-12 * k)


def test_nodes_weights_and_spans(basis):
    b = basis
    N = b.spans * b.quadrature
    assert b.nodes.shape == b.node_weights.shape == b.span.shape == (N,)
    assert b.B.shape == b.dB.shape == b.ddB.shape == (N, b.m)
    knots = _interior(b)
    # every node lies strictly inside its own span, in span-major increasing order
    assert np.all(b.nodes > knots[b.span]) and np.all(b.nodes < knots[b.span + 1])
    assert np.all(np.diff(b.nodes) > 0)
    np.testing.assert_array_equal(b.span, np.repeat(np.arange(b.spans), b.quadrature))
    assert np.all(b.node_weights > 0)
    # Σ w = tf (a sum of N positive terms: 1e-13 relative)
    assert b.node_weights.sum() == pytest.approx(b.tf, rel=1e-13)
    # and per span the weights sum to the span length
    per_span = b.node_weights.reshape(b.spans, b.quadrature).sum(axis=1)
    np.testing.assert_allclose(per_span, np.diff(knots), rtol=1e-13)


def test_quadrature_exact_for_degree_2k_minus_1_per_span(basis):
    b = basis
    k = b.quadrature
    rng = np.random.default_rng(3)
    knots = _interior(b)
    w = b.node_weights.reshape(b.spans, k)
    t = b.nodes.reshape(b.spans, k)
    for s in range(b.spans):
        lo, hi = knots[s], knots[s + 1]
        mid = 0.5 * (lo + hi)
        # a random polynomial of degree exactly 2k − 1 in (t − mid), coefficients O(1) after scaling
        coef = rng.normal(size=2 * k) / ((hi - lo) / 2) ** np.arange(2 * k)
        poly = np.polynomial.Polynomial(coef)
        anti = poly.integ()
        exact = anti(hi - mid) - anti(lo - mid)
        approx = float(w[s] @ poly(t[s] - mid))
        # Gauss–Legendre with k nodes is exact for degree ≤ 2k − 1: only rounding remains (1e-12 rel
        # to the integral of |p|, bounded by the span length · Σ|coef scaled| ≈ 2k·(hi − lo)).
        assert approx == pytest.approx(exact, abs=1e-12 * 2 * k * (hi - lo))
        # and it is NOT exact for degree 2k: the test discriminates (leading error term ∝ ((hi-lo)/2)^(2k+1))
        p2k = np.polynomial.Polynomial([0] * (2 * k) + [1.0 / ((hi - lo) / 2) ** (2 * k)])
        a2k = p2k.integ()
        err = abs(float(w[s] @ p2k(t[s] - mid)) - (a2k(hi - mid) - a2k(lo - mid)))
        assert err > 1e-6 * (hi - lo)


def test_local_equals_the_nonzero_columns(basis):
    b = basis
    d = b.degree
    N = b.nodes.size
    assert b.local.shape == (3, N, d + 1)
    full = (b.B, b.dB, b.ddB)
    for nu in range(3):
        M = full[nu]
        for kk in range(N):
            s = b.span[kk]
            np.testing.assert_array_equal(b.local[nu, kk], M[kk, s : s + d + 1])
            # outside the window every basis function (and derivative) vanishes
            outside = np.concatenate((M[kk, :s], M[kk, s + d + 1 :]))
            np.testing.assert_array_equal(outside, 0.0)
    # inside the window B is strictly positive at interior points of the span
    assert np.all(b.local[0] > 0)


def test_evaluate_clips_outside_the_interval():
    b = SplineBasis(9, 3, 1.0, 4)
    B_out = b.evaluate(np.array([-0.5, 1.5]))[0]
    B_end = b.evaluate(np.array([0.0, 1.0]))[0]
    np.testing.assert_array_equal(B_out, B_end)


def test_matches_scipy_design_matrix_at_random_times():
    """An independent evaluation: scipy's BSpline.design_matrix on the same knots."""
    from scipy.interpolate import BSpline

    b = SplineBasis(9, 3, 1.0, 10)
    t = _random_times(b, 30, seed=4)
    ref = BSpline.design_matrix(t, b.knots, b.degree).toarray()
    np.testing.assert_allclose(b.evaluate(t)[0], ref, atol=1e-14)


def test_matches_scipy_bspline_and_its_derivatives_at_times_and_knots(basis):
    """The Cox–de Boor evaluation against scipy's BSpline and its derivative splines, at
    random times and at every knot (the right-hand span at an interior knot, the last at tf;
    a degree-2 basis has a jump of its second derivative there)."""
    from scipy.interpolate import BSpline

    t = np.concatenate((_random_times(basis, 40, seed=8), basis.knots))
    spline = BSpline(basis.knots, np.eye(basis.m), basis.degree, extrapolate=False)
    spacing = basis.tf / basis.spans
    for nu, ours in enumerate(basis.evaluate(t)):
        ref = np.zeros_like(ours) if nu > basis.degree else (spline if nu == 0 else spline.derivative(nu))(t)
        np.testing.assert_allclose(ours, np.nan_to_num(ref), rtol=0, atol=1e-12 / spacing**nu)


def test_problems_with_the_same_grid_share_one_basis_equal_to_a_fresh_one():
    from helpers import lift

    a, b, c = lift(qf=[0.1, 0.2]), lift(qf=[-0.3, 0.4]), lift(qf=[0.1, 0.2], tf=1.7)
    assert a.basis is b.basis and c.basis is not a.basis  # shared only where (m, degree, tf, quadrature) agree
    fresh = SplineBasis(c.m, c.degree, c.tf, c.quadrature)
    for name in ("knots", "nodes", "node_weights", "B", "dB", "ddB", "local"):
        np.testing.assert_array_equal(getattr(c.basis, name), getattr(fresh, name))
    assert spline_basis(c.m, c.degree, 1.7, c.quadrature).tf == 1.7
