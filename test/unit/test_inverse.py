"""Inverse dead-zones (dz_control/inverse.py): NSI, SI and 'none' against SPEC section 1."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dz_control.inverse import (DeadZoneEstimate, apply_inverse, nonsmooth_inverse,
                                smooth_inverse)
from dz_plant.deadzone import deadzone_output
from dz_plant.errors import ParameterError

M_P, B_P, M_N, B_N = 36.65, 0.082, 38.54, -0.063
EST = DeadZoneEstimate(M_P, B_P, M_N, B_N)

slopes = st.floats(0.1, 100.0)
breakpoints = st.floats(1e-3, 2.0)
efforts = st.floats(-1e3, 1e3, allow_nan=False)


@given(u=efforts, m_p=slopes, b_p=breakpoints, m_n=slopes, b_n_mag=breakpoints)
def test_nonsmooth_inverse_is_exact(u: float, m_p: float, b_p: float, m_n: float,
                                    b_n_mag: float) -> None:
    b_n = -b_n_mag
    v = nonsmooth_inverse(u, m_p, b_p, m_n, b_n)
    np.testing.assert_allclose(deadzone_output(v, m_p, b_p, m_n, b_n), u,
                               atol=1e-9 * max(1.0, abs(u)) * max(m_p, m_n))


def test_nonsmooth_inverse_table() -> None:
    u = np.array([-2.0, -1e-6, 0.0, 1e-6, 2.0])
    expected = [-2.0 / M_N + B_N, -1e-6 / M_N + B_N, 0.0, 1e-6 / M_P + B_P, 2.0 / M_P + B_P]
    np.testing.assert_allclose(nonsmooth_inverse(u, M_P, B_P, M_N, B_N), expected, atol=1e-15)


@pytest.mark.parametrize('u', [-3.0, -0.5, -0.01, 0.01, 0.5, 3.0])
def test_smooth_inverse_tends_to_nonsmooth(u: float) -> None:
    nsi = float(nonsmooth_inverse(u, M_P, B_P, M_N, B_N))
    gaps = [abs(float(smooth_inverse(u, M_P, B_P, M_N, B_N, k)) - nsi)
            for k in (1.0, 10.0, 100.0, 1e3, 1e5, 1e8)]
    assert all(a > b for a, b in zip(gaps, gaps[1:]))
    assert gaps[-1] < 1e-6
    # The gap is the breakpoint times (1 - (2/pi) atan(k |u|)), from eq. 4 with |b_n| (erratum).
    band = B_P if u > 0 else abs(B_N)
    np.testing.assert_allclose(gaps[2], band * (1.0 - 2.0 / math.pi * math.atan(100.0 * abs(u))),
                               atol=1e-12)


@pytest.mark.parametrize('k_dz', [1e-3, 1.0, 100.0, 1e6])
def test_smooth_inverse_at_zero_is_zero(k_dz: float) -> None:
    assert float(smooth_inverse(0.0, M_P, B_P, M_N, B_N, k_dz)) == 0.0


# Subnormal demands are excluded: (2 b_p/pi) atan(k u) + u/m_p underflows to 0 V for
# |u| near 5e-324 N m (a voltage 20 orders of magnitude below one DAC step), not a sign error.
@given(u=st.floats(-1e3, 1e3, allow_subnormal=False).filter(lambda x: x != 0.0),
       k_dz=st.floats(1e-2, 1e6))
def test_smooth_inverse_keeps_the_sign_of_u(u: float, k_dz: float) -> None:
    # The erratum: with the printed 2 b_n / pi a small negative u gives a positive voltage.
    assert np.sign(smooth_inverse(u, M_P, B_P, M_N, B_N, k_dz)) == np.sign(u)


def _compensation_error(k_dz: float) -> float:
    u = np.linspace(-5.0, 5.0, 400001)
    v = smooth_inverse(u, M_P, B_P, M_N, B_N, k_dz)
    return float(np.max(np.abs(deadzone_output(v, M_P, B_P, M_N, B_N) - u)))


def test_smooth_inverse_error_is_bounded_and_shrinks() -> None:
    errors = [_compensation_error(k) for k in (1.0, 10.0, 100.0, 1e3, 1e4)]
    # Bounded by the torque the band hides, max(m_p b_p, m_n |b_n|) (SI never makes it worse
    # than no compensation), and strictly shrinking as k_dz grows (paper 002 eq. 7).
    assert max(errors) <= max(M_P * B_P, M_N * abs(B_N)) + 1e-9
    assert all(a > b for a, b in zip(errors, errors[1:]))
    assert errors[-1] < 0.02


@given(u=st.floats(-1e3, 1e3))
def test_none_scales_by_the_slopes_without_breakpoints(u: float) -> None:
    v = float(apply_inverse('none', u, EST))
    expected = u / M_P if u > 0 else u / M_N if u < 0 else 0.0
    np.testing.assert_allclose(v, expected, atol=1e-15)


def test_none_leaves_the_band_uncompensated() -> None:
    # Demands below m_p b_p = 3.0 N m (or m_n |b_n| = 2.4 N m) produce no torque at all.
    u = np.array([-2.0, -0.5, 0.5, 2.0, 3.0])
    v = apply_inverse('none', u, EST)
    np.testing.assert_allclose(deadzone_output(v, M_P, B_P, M_N, B_N), 0.0, atol=1e-12)
    np.testing.assert_allclose(deadzone_output(apply_inverse('none', 5.0, EST), M_P, B_P, M_N,
                                               B_N), 5.0 - M_P * B_P, atol=1e-12)


@pytest.mark.parametrize('kind', ['nonsmooth', 'smooth'])
def test_apply_inverse_dispatches(kind: str) -> None:
    u = np.linspace(-3.0, 3.0, 13)
    expected = (nonsmooth_inverse(u, M_P, B_P, M_N, B_N) if kind == 'nonsmooth'
                else smooth_inverse(u, M_P, B_P, M_N, B_N, 42.0))
    np.testing.assert_allclose(apply_inverse(kind, u, EST, 42.0), expected, atol=0.0)


def test_unknown_inverse_and_bad_estimates_raise() -> None:
    with pytest.raises(ParameterError, match='inverse'):
        apply_inverse('cubic', 1.0, EST)
    for kwargs, name in [(dict(m_p=0.0), 'deadzone.m_p'), (dict(m_n=-1.0), 'deadzone.m_n'),
                         (dict(b_p=-0.1), 'deadzone.b_p'), (dict(b_n=0.1), 'deadzone.b_n')]:
        with pytest.raises(ParameterError, match=name.replace('.', r'\.')):
            DeadZoneEstimate(**kwargs)
