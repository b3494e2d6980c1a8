"""Algebraic F estimators: signs, exactness for held inputs, lag, O(1) form, noise gain."""

import math

import numpy as np
import pytest

from components.control.estimator_math import (
    RecursiveFEstimator,
    continuous_f_estimate,
    estimator_weights,
    f_estimate_batch,
    held_input_integral,
    noise_gain,
    window_samples,
)

TS = 0.005


def run_recursive(z, u, nu, tau, alpha, **kw):
    est = RecursiveFEstimator(nu, TS, tau, alpha, **kw)
    out = np.full(len(z), np.nan)
    for k in range(len(z)):
        f = est.update(z[k], u[k - 1] if k else None)
        if f is not None:
            out[k] = f
    return out


def held_u(n, seed):
    rng = np.random.default_rng(seed)
    return rng.normal(0.0, 2.0, n)


@pytest.mark.parametrize("alpha", [1.5, -0.8])
@pytest.mark.parametrize("with_u", [False, True])
def test_nu1_exact_on_line_plus_held_input(alpha, with_u):
    # z' = F + alpha u with u held: z_k = c + F t_k + alpha P_k exactly
    n, F, c = 400, -3.7, 12.0
    t = np.arange(n) * TS
    u = held_u(n, 1) if with_u else np.zeros(n)
    z = c + F * t + alpha * held_input_integral(u, TS, 1)
    for tau in (0.025, 0.1):
        b = f_estimate_batch(z, u, TS, tau, alpha, 1)
        r = run_recursive(z, u, 1, tau, alpha)
        N = window_samples(tau, TS, 1)
        assert np.all(np.isnan(b[:N])) and np.all(np.isnan(r[:N]))
        np.testing.assert_allclose(b[N:], F, rtol=0, atol=1e-9)
        np.testing.assert_allclose(r[N:], F, rtol=0, atol=1e-9)


@pytest.mark.parametrize("alpha", [1.95, -0.5])
@pytest.mark.parametrize("with_u", [False, True])
def test_nu2_exact_on_parabola_plus_held_input(alpha, with_u):
    # z'' = F + alpha u with u held: z_k = c + v0 t + F t^2 / 2 + alpha P_k exactly
    n, F, c, v0 = 400, 2.3, -5.0, 0.7
    t = np.arange(n) * TS
    u = held_u(n, 2) if with_u else np.zeros(n)
    z = c + v0 * t + 0.5 * F * t * t + alpha * held_input_integral(u, TS, 2)
    for tau in (0.025, 0.1):
        N = window_samples(tau, TS, 2)
        b = f_estimate_batch(z, u, TS, tau, alpha, 2)
        r = run_recursive(z, u, 2, tau, alpha)
        np.testing.assert_allclose(b[N:], F, rtol=0, atol=1e-7)
        np.testing.assert_allclose(r[N:], F, rtol=0, atol=1e-7)


def test_held_input_integral_matches_exact_double_integral():
    # u held over [t_k, t_k+1): P(t_k) = int_0^t_k int_0^s u = sum over pieces, compared with the
    # exact integral of a piecewise-constant function by quadrature of its primitive
    u = np.array([1.0, -2.0, 0.5, 3.0, 0.0])
    p1 = held_input_integral(u, TS, 1)
    p2 = held_input_integral(u, TS, 2)
    v = np.concatenate([[0.0], np.cumsum(u[:-1] * TS)])
    np.testing.assert_allclose(p1, v)
    exact = [0.0]
    for k in range(len(u) - 1):
        exact.append(exact[-1] + v[k] * TS + 0.5 * u[k] * TS * TS)
    np.testing.assert_allclose(p2, exact)


@pytest.mark.parametrize("nu", [1, 2])
def test_continuous_forms_have_the_notes_signs(nu):
    # the continuous integrals of the notes return F on the closed-form signals; the seed's printed
    # minus on the nu = 2 z-term would return -F
    tau, F, alpha = 0.1, 4.0, 1.95
    t = 1.0
    if nu == 1:
        est = continuous_f_estimate(lambda s: 3.0 + F * s, lambda s: 0.0, t, tau, alpha, 1)
        assert est == pytest.approx(F, rel=1e-9)
        # with a constant input: z = (F + alpha u0) t
        u0 = -0.7
        est = continuous_f_estimate(lambda s: (F + alpha * u0) * s, lambda s: u0, t, tau, alpha, 1)
        assert est == pytest.approx(F, rel=1e-9)
    else:
        est = continuous_f_estimate(lambda s: 0.5 * F * s * s, lambda s: 0.0, t, tau, alpha, 2)
        assert est == pytest.approx(F, rel=1e-8)
        u0 = 0.4
        z = lambda s: 0.5 * (F + alpha * u0) * s * s + 2.0 * s - 1.0  # noqa: E731
        est = continuous_f_estimate(z, lambda s: u0, t, tau, alpha, 2)
        assert est == pytest.approx(F, rel=1e-8)
        # the seed's sign (z-term negated) is wrong
        from scipy.integrate import quad
        t0 = t - tau
        iz, _ = quad(lambda s: (tau**2 - 6 * tau * s + 6 * s * s) * 0.5 * F * (t0 + s) ** 2, 0, tau)
        seed = -60.0 / tau**5 * iz
        assert seed == pytest.approx(-F, rel=1e-6)


@pytest.mark.parametrize("nu", [1, 2])
def test_discrete_form_agrees_with_continuous_integrals_for_smooth_signals(nu):
    # a smooth output and a slowly varying input: the held-input discrete form converges to the
    # continuous integrals (difference O(Ts))
    alpha, tau = 1.5, 0.1
    n = 200
    t = np.arange(n) * TS
    zf = lambda s: np.sin(2.0 * s) + 0.3 * s * s  # noqa: E731
    uf = lambda s: np.cos(1.5 * s)  # noqa: E731
    k = n - 1
    b = f_estimate_batch(zf(t), uf(t), TS, tau, alpha, nu)[k]
    c = continuous_f_estimate(zf, uf, t[k], tau, alpha, nu)
    assert abs(b - c) < 0.02 * (1 + abs(c))


def test_constant_offset_of_z_does_not_leak():
    # the trapezoid discretisation leaks ~60 Ts^2 / tau^4 per unit offset; this form leaks nothing
    z = np.full(100, 1000.0)
    u = np.zeros(100)
    for nu in (1, 2):
        b = f_estimate_batch(z, u, TS, 0.1, 1.0, nu)
        assert np.nanmax(np.abs(b)) < 1e-8


@pytest.mark.parametrize("nu", [1, 2])
def test_lag_is_half_the_window_on_a_ramp(nu):
    # F = a t, u = 0: nu = 1 z = a t^2 / 2, nu = 2 z = a t^3 / 6; the LS fit differentiates at the
    # window centre, so F_est(t) = a (t - tau / 2) exactly
    a = 3.0
    n = 300
    t = np.arange(n) * TS
    z = a * t**2 / 2 if nu == 1 else a * t**3 / 6
    for tau in (0.05, 0.1, 0.25):
        N = window_samples(tau, TS, nu)
        r = run_recursive(z, np.zeros(n), nu, tau, 1.0)
        np.testing.assert_allclose(r[N:], a * (t[N:] - 0.5 * N * TS), atol=1e-7)
        est = RecursiveFEstimator(nu, TS, tau, 1.0)
        assert est.lag == pytest.approx(tau / 2)


@pytest.mark.parametrize("nu,tau,alpha", [(1, 0.25, 1.5), (2, 0.025, 1.95), (2, 0.1, -1.95),
                                          (2, 0.05, 0.5)])
def test_recursive_matches_batch_over_a_long_run(nu, tau, alpha):
    # 100 s at 200 Hz with an input that drifts (P grows like t^nu without re-basing)
    n = 20000
    rng = np.random.default_rng(7)
    t = np.arange(n) * TS
    u = 3.0 + np.cumsum(rng.normal(0, 0.02, n))
    z = 50.0 + np.sin(0.7 * t) + rng.normal(0.0, 0.01, n)
    b = f_estimate_batch(z, u, TS, tau, alpha, nu)
    r = run_recursive(z, u, nu, tau, alpha)
    N = window_samples(tau, TS, nu)
    scale = np.max(np.abs(b[N:]))
    assert np.max(np.abs(r[N:] - b[N:])) <= 1e-9 * max(1.0, scale)


def test_recursive_reset_and_ready():
    est = RecursiveFEstimator(2, TS, 0.05, 1.0)
    N = est.n
    for k in range(N):
        assert est.update(float(k)) is None
        assert not est.ready
    assert est.update(float(N)) == pytest.approx(0.0, abs=1e-9)
    assert est.ready
    est.reset()
    assert not est.ready and est.update(1.0) is None


def test_weights_are_savgol_and_polynomial():
    est = RecursiveFEstimator(2, TS, 0.1, 1.0)
    np.testing.assert_allclose(est.weights, estimator_weights(20, 2, TS), rtol=1e-10, atol=1e-6)
    # LS second-derivative weights: sum c = 0, sum c j = 0, sum c j^2 / 2 Ts^2 = 1
    c = estimator_weights(20, 2, TS)
    j = np.arange(21)
    assert abs(c.sum()) < 1e-8 and abs((c * j).sum()) < 1e-7
    assert (c * (j * TS) ** 2).sum() / 2 == pytest.approx(1.0)


def test_noise_gain_figures_of_the_notes():
    # nu = 2 at Ts = 5 ms: about 2.7e3 (N = 10), 534 (N = 20), 58 (N = 50)
    assert noise_gain(0.05, TS, 2) == pytest.approx(2.7e3, rel=0.02)
    assert noise_gain(0.10, TS, 2) == pytest.approx(534, rel=0.01)
    assert noise_gain(0.25, TS, 2) == pytest.approx(58, rel=0.01)
    # nu = 1 closed form: sqrt(12 / (N (N + 1) (N + 2))) / Ts
    N = 20
    assert noise_gain(N * TS, TS, 1) == pytest.approx(math.sqrt(12 / (N * (N + 1) * (N + 2))) / TS)
    # empirical: std of F_est on unit white noise equals the gain
    rng = np.random.default_rng(3)
    z = rng.normal(0.0, 1.0, 40000)
    b = f_estimate_batch(z, np.zeros_like(z), TS, 0.1, 1.95, 2)
    assert np.nanstd(b) == pytest.approx(534, rel=0.05)


def test_window_too_short_is_an_error():
    # the paper's tau = 0.25 ms is less than one sample at 200 Hz
    with pytest.raises(ValueError, match="N=0"):
        window_samples(0.25e-3, TS, 1)
    with pytest.raises(ValueError):
        RecursiveFEstimator(2, TS, 0.005, 1.0)
    assert window_samples(0.01, TS, 2) == 2


# ----------------------------------------------------------------------------- compiled hot path

def _bits(x):
    return None if x is None else np.float64(x).tobytes()


def test_fma_rounds_once():
    from fractions import Fraction

    from components.control.estimator_math import fma
    rng = np.random.default_rng(4)
    for a, b, c in rng.standard_normal((2000, 3)) * 10.0 ** rng.integers(-5, 6, (2000, 3)):
        a, b, c = float(a), float(b), float(c)
        assert fma(a, b, c) == float(Fraction(a) * Fraction(b) + Fraction(c))
    x = 1.0 + 2.0**-30
    assert fma(x, x, -(x * x)) == 2.0**-60   # the product's low part, lost without fusion


def test_dot_mode_reproduces_np_dot():
    from components.control.estimator_math import _dot_kernel, dot_mode
    DOT_MODE = dot_mode()
    if DOT_MODE == 2:
        pytest.skip("np.dot is neither a fused nor a plain sequential sum here: the kernel defers to it")
    rng = np.random.default_rng(9)
    for k in range(3000):
        a = rng.standard_normal(2 + k % 2) * 10.0 ** rng.integers(-4, 5, 2 + k % 2)
        s = rng.standard_normal(2 + k % 2) * 10.0 ** rng.integers(-4, 5, 2 + k % 2)
        assert _dot_kernel(a, s, DOT_MODE) == float(np.dot(a, s))
