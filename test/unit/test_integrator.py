"""RK4 and the delay history buffer: exactness on polynomials, constant initial history."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dz_plant.integrator import DelayBuffer, rk4_step

coef = st.floats(-3.0, 3.0)


def _cubic(c: tuple[float, float, float, float], t: np.ndarray | float) -> np.ndarray:
    return c[0] + c[1] * t + c[2] * t ** 2 + c[3] * t ** 3


def _cubic_rate(c: tuple[float, float, float, float], t: np.ndarray | float) -> np.ndarray:
    return c[1] + 2 * c[2] * t + 3 * c[3] * t ** 2


def _filled(c, tau: float, h: float, n: int) -> DelayBuffer:
    """A buffer holding the cubic ``c`` at ``t = 0, h, .., (n-1) h``; history ``c(0)`` before."""
    buf = DelayBuffer(tau, h, np.array([_cubic(c, 0.0)]))
    for k in range(n):
        t = k * h
        buf.push(np.array([_cubic(c, t)]), np.array([_cubic_rate(c, t)]))
    return buf


@given(c=st.tuples(coef, coef, coef, coef), s=st.floats(0.0, 1.0))
@settings(max_examples=60, deadline=None)
def test_hermite_read_is_exact_for_cubic_trajectories(c, s: float) -> None:
    tau, h, n = 0.2, 0.01, 12  # n within the ring's capacity: every sample still held
    buf = _filled(c, tau, h, n)
    # Any delayed time inside the stored span [0, (n-1) h].
    t_delayed = s * (n - 1) * h
    np.testing.assert_allclose(buf.read(t_delayed + tau), [_cubic(c, t_delayed)], atol=1e-12)


@pytest.mark.parametrize('k', [0, 1, 5, 11])
def test_read_at_grid_points_returns_the_stored_sample(k: int) -> None:
    tau, h = 0.2, 0.01
    # A non-smooth trajectory with inconsistent slopes: only the stored value may come back.
    values = [np.array([np.sin(10 * i), np.exp(i / 5)]) for i in range(12)]
    buf = DelayBuffer(tau, h, values[0])  # sample 0 is the initial state, as in the simulator
    for v in values:
        buf.push(v, np.array([100.0, -100.0]))
    out = buf.read(k * h + tau)
    np.testing.assert_array_equal(out, values[k])


@pytest.mark.parametrize('t', [0.0, 0.01, 0.049, 0.05])
def test_constant_initial_history_before_the_first_sample(t: float) -> None:
    x0 = np.array([2.0, 0.5, -2.0])
    buf = DelayBuffer(0.05, 0.01, x0)
    # Sample 0 is x0 with a large slope, sample 1 far off: neither may leak into t - tau <= 0.
    buf.push(x0, np.full(3, 50.0))
    buf.push(x0 + 1.0, np.zeros(3))
    np.testing.assert_array_equal(buf.read(t), x0)


def test_ring_buffer_keeps_the_window_and_forgets_older_samples() -> None:
    tau, h = 0.05, 0.01
    c = (0.3, -1.0, 0.5, 0.2)
    buf = _filled(c, tau, h, 200)  # wraps the ring (capacity ceil(tau/h) + 4 = 9) many times
    t_now = 199 * h
    for frac in (0.0, 0.25, 0.5, 1.0):
        t = t_now - h + frac * h  # RK4 stage times of the last step read back to t - tau
        np.testing.assert_allclose(buf.read(t), [_cubic(c, t - tau)], rtol=1e-12)
    with pytest.raises(IndexError):
        buf.read(10 * h + tau)


def test_batch_axes_are_kept() -> None:
    h, tau = 0.01, 0.03
    x0 = np.zeros((4, 3))
    buf = DelayBuffer(tau, h, x0)
    for k in range(8):
        buf.push(np.full((4, 3), float(k)), np.full((4, 3), 1.0 / h))  # x = t / h, linear
    np.testing.assert_allclose(buf.read(2.5 * h + tau), np.full((4, 3), 2.5), atol=1e-12)


def test_delay_must_be_positive() -> None:
    with pytest.raises(ValueError, match='delay'):
        DelayBuffer(0.0, 0.01, np.zeros(1))


@given(c=st.tuples(coef, coef, coef, coef), t0=st.floats(-2.0, 2.0), h=st.floats(0.01, 0.5))
@settings(max_examples=40, deadline=None)
def test_rk4_is_exact_for_cubic_quadratures(c, t0: float, h: float) -> None:
    """x' = p(t) with deg p <= 3: RK4 reduces to Simpson's rule, exact."""
    x0 = np.array([1.5])

    def f(t: float, x: np.ndarray) -> np.ndarray:
        return np.array([_cubic(c, t)])

    def primitive(t: float) -> float:
        return c[0] * t + c[1] * t ** 2 / 2 + c[2] * t ** 3 / 3 + c[3] * t ** 4 / 4

    x1 = rk4_step(f, t0, x0, h)
    np.testing.assert_allclose(x1, x0 + primitive(t0 + h) - primitive(t0), atol=1e-11)


def test_rk4_global_error_is_fourth_order() -> None:
    def f(t: float, x: np.ndarray) -> np.ndarray:
        return np.array([x[1], -x[0]])

    errors = []
    for n in (20, 40):
        h, x = 1.0 / n, np.array([1.0, 0.0])
        for k in range(n):
            x = rk4_step(f, k * h, x, h)
        errors.append(abs(x[0] - np.cos(1.0)))
    assert 14.0 < errors[0] / errors[1] < 18.0  # 2^4 = 16
