"""Paper 001's backstepping stabilizer: the law, its inverse, and the closed loop offline."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dz_control.config import build_control_law, controller_defaults
from dz_control.controllers import controller_class
from dz_control.controllers.backstepping import (Backstepping, BacksteppingGains,
                                                 backstepping_law, exponents)
from dz_control.controllers.base import MeasuredState
from dz_control.inverse import nonsmooth_inverse
from dz_control.reference import ReferenceSample
from dz_control.scenario import load_scenario
from dz_control.simulate import simulate
from dz_plant.config import build_plant
from dz_plant.errors import ParameterError
from dz_plant.models import make_model

EX1 = BacksteppingGains(g=(9.0, 15.0), theta=2.0 / 3.0)
EX2 = BacksteppingGains(g=(6.0, 10.0, 15.0), theta=0.0)
ZERO = ReferenceSample(0.0, 0.0, 0.0)
state = st.floats(-3.0, 3.0)


def _odd(z: float, p: int, q: int) -> float:
    return math.copysign(abs(z) ** (p / q), z)


def _alpha_2_paper(x1: float, x2: float) -> float:
    """Eq. 39 as printed: alpha_2 = -15 (x2 + 9 x1^(5/3))^(7/5)."""
    return -15.0 * _odd(x2 + 9.0 * _odd(x1, 5, 3), 7, 5)


def _alpha_3_paper(x1: float, x2: float, x3: float) -> float:
    """Eq. 41 as printed: alpha_3 = -15 (x3 + 10 (x2 + 6 x1))."""
    return -15.0 * (x3 + 10.0 * (x2 + 6.0 * x1))


def _eq7(alpha: float, m_min: float, b_r_max: float, b_l_max: float) -> float:
    """Paper 001 eq. 7, written directly."""
    if alpha > 0.0:
        return alpha / m_min + b_r_max
    if alpha < 0.0:
        return alpha / m_min - b_l_max
    return 0.0


@pytest.mark.parametrize('theta, n, expected', [
    (2.0 / 3.0, 2, [5.0 / 3.0, 7.0 / 5.0]),      # eps = 1, 5/3, 7/3
    (2.0 / 3.0, 3, [5.0 / 3.0, 7.0 / 5.0, 9.0 / 7.0]),
    (0.0, 3, [1.0, 1.0, 1.0]),
    (2.0, 2, [3.0, 5.0 / 3.0]),                  # Theta = 2/1: eps = 1, 3, 5
])
def test_exponents(theta: float, n: int, expected: list[float]) -> None:
    np.testing.assert_allclose(exponents(n, theta), expected, rtol=1e-15)


# Hand-computed steps: x1 = 1/8 gives 9 x1^(5/3) = 9/32; the x2 values make zeta_2 = 32 or -1.
@pytest.mark.parametrize('gains, x, alpha, zeta', [
    (EX1, [0.125, 32.0 - 0.28125], -15.0 * 128.0, [0.125, 32.0]),
    (EX1, [-0.125, -1.0 + 0.28125], 15.0, [-0.125, -1.0]),
    (EX1, [0.0, 0.0], 0.0, [0.0, 0.0]),
    (EX1, [-8.0, 288.0], 0.0, [-8.0, 0.0]),             # 9 (-8)^(5/3) = -288: zeta_2 = 0
    (EX2, [1.0, -2.0, 3.0], -645.0, [1.0, 4.0, 43.0]),  # x2 + 6 x1 = 4, x3 + 40 = 43
    (EX2, [0.0, 0.0, -2.0], 30.0, [0.0, 0.0, -2.0]),
])
def test_law_against_hand_computed_steps(gains, x, alpha, zeta) -> None:
    ctrl = Backstepping(gains)
    u = ctrl.step(MeasuredState(0.0, np.array(x), np.zeros(len(x))), ZERO, 5e-4)
    np.testing.assert_allclose(u, alpha, rtol=1e-13, atol=1e-12)
    sig = ctrl.signals()
    np.testing.assert_allclose([sig[f'zeta_{i + 1}'] for i in range(len(x))], zeta,
                               rtol=1e-13, atol=1e-12)
    assert sig['alpha'] == u


@given(x1=state, x2=state, x3=state)
@settings(max_examples=80, deadline=None)
def test_law_equals_the_papers_closed_forms(x1: float, x2: float, x3: float) -> None:
    a2, _ = backstepping_law(np.array([x1, x2]), 0.0, EX1.g, EX1.theta)
    np.testing.assert_allclose(a2, _alpha_2_paper(x1, x2), rtol=1e-12, atol=1e-12)
    a3, _ = backstepping_law(np.array([x1, x2, x3]), 0.0, EX2.g, EX2.theta)
    np.testing.assert_allclose(a3, _alpha_3_paper(x1, x2, x3), rtol=1e-12, atol=1e-9)


def test_set_point_shifts_zeta_1_only() -> None:
    a, zeta = backstepping_law(np.array([1.5, 2.0, 3.0]), 0.5, EX2.g, EX2.theta)
    assert zeta[0] == 1.0
    assert a == pytest.approx(_alpha_3_paper(1.0, 2.0, 3.0), rel=1e-13)


def test_extra_measured_states_are_ignored_and_missing_ones_rejected() -> None:
    ctrl = Backstepping(EX1)
    u = ctrl.step(MeasuredState(0.0, np.array([0.1, 0.2, 99.0]), np.zeros(3)), ZERO, 5e-4)
    assert u == pytest.approx(_alpha_2_paper(0.1, 0.2), rel=1e-13)
    with pytest.raises(ValueError, match='2 measured states'):
        ctrl.step(MeasuredState(0.0, np.array([0.1]), np.zeros(1)), ZERO, 5e-4)


@pytest.mark.parametrize('g, match', [((9.0, 0.0), 'gains.g must be > 0'),
                                      ((), 'gains.g'), ((1.0, math.nan), 'gains.g')])
def test_invalid_gains_are_rejected(g, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        BacksteppingGains(g=g)
    with pytest.raises(ParameterError, match='gains.theta'):
        Backstepping(BacksteppingGains(theta=-1.0))


def test_order_must_match_the_nominal_model() -> None:
    with pytest.raises(ParameterError, match='gains.g must have 3 entries'):
        Backstepping(EX1, make_model('delay_example_2'))
    ctrl = Backstepping(EX2, make_model('delay_example_2'))
    with pytest.raises(ParameterError, match='gains.g must have 3 entries'):
        ctrl.set_params(EX1)
    ctrl.set_params(BacksteppingGains(g=(1.0, 2.0, 3.0), theta=0.0))
    assert ctrl.params.g == (1.0, 2.0, 3.0)


def test_registry_and_declared_defaults() -> None:
    assert controller_class('backstepping') is Backstepping
    specs = controller_defaults('backstepping')
    assert specs['gains.g'].default == [9.0, 15.0]
    assert specs['gains.theta'].default == pytest.approx(2.0 / 3.0)


# -- eq. 7 is the non-smooth inverse with the bounds as estimates ------------------------------
@given(alpha=st.one_of(st.just(0.0), st.floats(-100.0, 100.0)),
       m_min=st.floats(0.1, 5.0), b_r=st.floats(0.0, 2.0), b_l=st.floats(0.0, 2.0))
@settings(max_examples=100, deadline=None)
def test_eq7_is_the_nonsmooth_inverse_with_the_bounds(alpha, m_min, b_r, b_l) -> None:
    v = nonsmooth_inverse(alpha, m_p=m_min, b_p=b_r, m_n=m_min, b_n=-b_l)
    np.testing.assert_allclose(v, _eq7(alpha, m_min, b_r, b_l), rtol=1e-15, atol=0.0)


@pytest.mark.parametrize('scenario, b_max', [('delay_example_1', 0.5), ('delay_example_2', 1.5)])
@given(x=st.lists(state, min_size=3, max_size=3))
@settings(max_examples=40, deadline=None)
def test_scenario_law_sends_eq7_with_the_papers_bounds(scenario: str, b_max: float,
                                                       x: list[float]) -> None:
    law, _ = build_control_law(load_scenario(scenario)['controller'])
    n = len(law.controller.params.g)
    out = law.compute(1.0, np.array(x[:n]), np.zeros(n), 5e-4)
    assert out.voltage == _eq7(out.effort, 1.0, b_max, b_max)


@pytest.mark.parametrize('scenario', ['delay_example_1', 'delay_example_2'])
def test_scenario_estimates_are_the_plants_assumption_2_bounds(scenario: str) -> None:
    sections = load_scenario(scenario)
    _, sim = build_plant(sections['plant'])
    law, _ = build_control_law(sections['controller'])
    m_min, b_p_max, b_n_min = sim.deadzone.bounds()
    e = law.estimate
    assert (e.m_p, e.m_n, e.b_p, e.b_n) == (m_min, m_min, b_p_max, b_n_min)


@pytest.mark.parametrize('scenario', ['delay_example_1', 'delay_example_2'])
@given(alpha=st.floats(-20.0, 20.0).filter(lambda a: a != 0.0), t=st.floats(0.0, 20.0))
@settings(max_examples=60, deadline=None)
def test_overcompensation_sign_property(scenario: str, alpha: float, t: float) -> None:
    """Eq. 29: with the true time-varying dead-zone, u(v) - alpha has the sign of alpha."""
    sections = load_scenario(scenario)
    _, sim = build_plant(sections['plant'])
    law, _ = build_control_law(sections['controller'])
    e = law.estimate
    v = nonsmooth_inverse(alpha, e.m_p, e.b_p, e.m_n, e.b_n)
    excess = float(sim.deadzone(v, t)) - alpha
    assert excess * alpha >= -1e-12 * abs(alpha)


# -- offline closed loop: the project's acceptance criterion -----------------------------------
@pytest.mark.slow
@pytest.mark.parametrize('scenario', ['delay_example_1', 'delay_example_2'])
def test_examples_stay_bounded_and_converge(scenario: str) -> None:
    """All states (eta included) bounded, and within 0.05 of zero after the 10 s run."""
    sections = load_scenario(scenario)
    duration = sections['run']['duration_s']
    assert duration == 10.0
    trace = simulate(sections['plant'], sections['controller'], duration)
    x = trace.true_state
    assert np.all(np.isfinite(x))
    norm = np.linalg.norm(x, axis=1)
    # Peaks measured: 3.02 (example 1), 12.6 (example 2); bound at about twice that.
    assert norm.max() < {'delay_example_1': 6.0, 'delay_example_2': 25.0}[scenario]
    assert np.max(np.abs(x[-1])) < 0.05, x[-1]
    # The command never saturates the scenario's DAC range.
    plant = sections['plant']
    assert plant['sensors.dac_min_v'] < trace.voltage.min()
    assert trace.voltage.max() < plant['sensors.dac_max_v']
