"""The actuator dead-zone ``DZ(v)`` of SPEC section 1 (dz_plant/deadzone.py)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dz_plant.deadzone import DeadZone, deadzone_output, from_paper001
from dz_plant.errors import ParameterError

# Paper 002's identified dead-zone (section 4.2).
M_P, B_P, M_N, B_N = 36.65, 0.082, 38.54, -0.063
PMSM_DZ = DeadZone(M_P, B_P, M_N, B_N)


@pytest.mark.parametrize(('v', 'expected'), [
    (1.0, M_P * (1.0 - B_P)),          # right branch
    (10.0, M_P * (10.0 - B_P)),
    (B_P, 0.0),                         # right breakpoint belongs to the right branch, output 0
    (B_P + 1e-3, M_P * 1e-3),
    (0.05, 0.0),                        # inside the band
    (0.0, 0.0),
    (-0.05, 0.0),
    (B_N, 0.0),                         # left breakpoint
    (B_N - 1e-3, -M_N * 1e-3),
    (-1.0, M_N * (-1.0 - B_N)),         # left branch
    (-10.0, M_N * (-10.0 - B_N)),
])
def test_deadzone_table(v: float, expected: float) -> None:
    np.testing.assert_allclose(PMSM_DZ(v), expected, atol=1e-12)
    np.testing.assert_allclose(deadzone_output(v, M_P, B_P, M_N, B_N), expected, atol=1e-12)


def test_deadzone_is_vectorized() -> None:
    v = np.linspace(-2.0, 2.0, 24).reshape(4, 6)
    out = PMSM_DZ(v)
    assert out.shape == v.shape
    expected = np.array([[float(PMSM_DZ(x)) for x in row] for row in v])
    np.testing.assert_allclose(out, expected, atol=1e-12)
    # Broadcasting of per-element parameters (a batch of dead-zones).
    b_p = np.array([0.1, 0.2, 0.3])
    np.testing.assert_allclose(deadzone_output(0.25, 1.0, b_p, 1.0, -0.1), [0.15, 0.05, 0.0],
                               atol=1e-12)


@given(st.floats(-20.0, 20.0), st.floats(-20.0, 20.0))
def test_deadzone_is_monotone(a: float, b: float) -> None:
    lo, hi = sorted((a, b))
    assert PMSM_DZ(lo) <= PMSM_DZ(hi)


@pytest.mark.parametrize('t', [0.0, 0.7, math.pi / 2, 2.0, 4.0, 3 * math.pi / 2])
def test_time_varying_band_paper001_example1(t: float) -> None:
    # b_r(t) = 0.4 + 0.1 sin t, b_l(t) = 0.4 - 0.1 sin t, m = 1 (paper 001 example 1).
    dz = from_paper001(1.0, 0.4, 0.4, b_r_amp=0.1, b_l_amp=-0.1)
    b_r = 0.4 + 0.1 * math.sin(t)
    b_l = 0.4 - 0.1 * math.sin(t)
    m_p, b_p, m_n, b_n = dz.parameters_at(t)
    np.testing.assert_allclose([m_p, b_p, m_n, b_n], [1.0, b_r, 1.0, -b_l], atol=1e-12)
    for v, expected in [(1.0, 1.0 - b_r), (b_r, 0.0), (0.0, 0.0), (-b_l, 0.0),
                        (-1.0, -1.0 + b_l)]:
        np.testing.assert_allclose(dz(v, t), expected, atol=1e-12)


@pytest.mark.parametrize('t', [0.0, 1.0, math.pi / 2, 3.0, 3 * math.pi / 2, 5.5])
def test_time_varying_band_paper001_example2_moves_and_stays_one_wide(t: float) -> None:
    # b_r(t) = 0.5 + sin t, b_l(t) = 0.5 - sin t: the band leaves zero but stays 1 wide.
    dz = from_paper001(1.0, 0.5, 0.5, b_r_amp=1.0, b_l_amp=-1.0)
    _, b_p, _, b_n = dz.parameters_at(t)
    np.testing.assert_allclose(b_p - b_n, 1.0, atol=1e-12)
    np.testing.assert_allclose(dz(0.5 * (b_p + b_n), t), 0.0, atol=1e-12)
    np.testing.assert_allclose(dz(b_p + 0.3, t), 0.3, atol=1e-12)
    np.testing.assert_allclose(dz(b_n - 0.3, t), -0.3, atol=1e-12)


def test_time_varying_is_vectorized_over_t() -> None:
    dz = from_paper001(1.0, 0.4, 0.4, b_r_amp=0.1, b_l_amp=-0.1)
    t = np.linspace(0.0, 6.0, 13)
    out = dz(0.45, t)
    expected = [float(dz(0.45, ti)) for ti in t]
    np.testing.assert_allclose(out, expected, atol=1e-12)
    np.testing.assert_allclose(out, np.maximum(0.45 - (0.4 + 0.1 * np.sin(t)), 0.0), atol=1e-12)


@pytest.mark.parametrize(('kwargs', 'name'), [
    (dict(m_p=0.0, b_p=0.1, m_n=1.0, b_n=-0.1), 'deadzone.m_p'),
    (dict(m_p=1.0, b_p=0.1, m_n=-1.0, b_n=-0.1), 'deadzone.m_n'),
    (dict(m_p=1.0, b_p=-0.1, m_n=1.0, b_n=-0.2), 'deadzone.b_p'),
    (dict(m_p=1.0, b_p=0.1, m_n=1.0, b_n=0.05), 'deadzone.b_n'),
    (dict(m_p=float('nan'), b_p=0.1, m_n=1.0, b_n=-0.1), 'deadzone.m_p'),
    (dict(m_p=1.0, b_p=float('inf'), m_n=1.0, b_n=-0.1), 'deadzone.b_p'),
    (dict(m_p=1.0, b_p=0.1, m_n=1.0, b_n=-0.1, m_p_amp=1.0), 'deadzone.m_p'),
    (dict(m_p=1.0, b_p=0.1, m_n=1.0, b_n=-0.1, b_p_amp=0.2, b_n_amp=-0.2), 'deadzone.b_n'),
    (dict(m_p=1.0, b_p=0.1, m_n=1.0, b_n=-0.1, b_p_amp=0.05, omega=0.0), 'deadzone.omega'),
])
def test_invalid_parameters_raise_naming_the_parameter(kwargs: dict, name: str) -> None:
    with pytest.raises(ParameterError, match=name.replace('.', r'\.')):
        DeadZone(**kwargs)


def test_bounds_cover_the_variation() -> None:
    dz = from_paper001(1.0, 0.5, 0.5, b_r_amp=1.0, b_l_amp=-1.0)
    m_min, b_p_max, b_n_min = dz.bounds()
    t = np.linspace(0.0, 2 * math.pi, 721)
    m_p, b_p, m_n, b_n = dz.parameters_at(t)
    assert m_min <= min(m_p.min(), m_n.min())
    np.testing.assert_allclose([b_p_max, b_n_min], [b_p.max(), b_n.min()], atol=1e-4)
