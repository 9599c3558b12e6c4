"""PD with gravity compensation and PDDZ (paper 000), their scenarios, and the closed loop."""
from __future__ import annotations

import numpy as np
import pytest

from dz_control.config import build_control_law, controller_defaults
from dz_control.controllers import MeasuredState, controller_class
from dz_control.controllers.pd import PDDZ, PDDZGains, PDGravity, PDGravityGains, pd_law
from dz_control.metrics import rmse
from dz_control.reference import ReferenceSample
from dz_control.scenario import load_scenario
from dz_control.simulate import simulate
from dz_plant.config import build_plant, plant_defaults
from dz_plant.errors import ParameterError
from dz_plant.models import make_model
from dz_plant.models.pendulum import CartPendulumParams, FurutaParams

SCENARIOS = ['cart_pendulum', 'furuta']


def _n1_by_hand(model: str, th: float, xd: float, thd: float) -> float:
    """Lemma 2's n_1 written out (our sign convention, see dz_plant/models/pendulum.py)."""
    if model == 'cart_pendulum':
        p = CartPendulumParams()
        return 0.5 * p.pendulum_mass * p.pendulum_length * np.sin(th) * thd ** 2
    f = FurutaParams()
    a = f.pendulum_mass * f.pendulum_length ** 2 * np.sin(th) * np.cos(th)
    b = f.pendulum_mass * f.pendulum_length * f.arm_length * np.sin(th)
    return a * xd * thd + 0.5 * b * thd ** 2


# model, q1, th, q1', th', x_d, x_d'
STEPS = [
    ('cart_pendulum', 0.0, 0.1, 0.0, 0.0, 0.0, 0.0),
    ('cart_pendulum', 2.0, -0.05, -1.5, 0.3, 0.0, 0.0),
    ('cart_pendulum', -7.0, 0.02, 4.0, -2.0, 0.01, 0.0),
    ('furuta', 0.0, 0.1, 0.0, 0.0, 0.0, 0.0),
    ('furuta', 3.0, -0.05, 2.5, 0.4, 0.0, 0.0),
    ('furuta', -12.0, 0.3, -6.0, -1.0, 0.05, 0.2),
]


def _state(q1: float, th: float, q1d: float, thd: float) -> MeasuredState:
    return MeasuredState(0.0, np.array([q1, th]), np.array([q1d, thd]))


@pytest.mark.parametrize('model, q1, th, q1d, thd, xd, xdd', STEPS)
def test_pddz_step_by_hand(model: str, q1: float, th: float, q1d: float, thd: float, xd: float,
                           xdd: float) -> None:
    """u = -200 e12 - 20 e22 + n_1 - 0.01 sign(e22), eq. 18 with the printed gains."""
    ctrl = PDDZ(model=make_model(model))
    u = ctrl.step(_state(q1, th, q1d, thd), ReferenceSample(xd, xdd, 0.0), 5e-4)
    e, ed = th - xd, thd - xdd
    expected = -200.0 * e - 20.0 * ed + _n1_by_hand(model, th, q1d, thd) - 0.01 * np.sign(ed)
    np.testing.assert_allclose(u, expected, atol=1e-12)


@pytest.mark.parametrize('model, q1, th, q1d, thd, xd, xdd', STEPS)
def test_pd_gravity_step_by_hand(model: str, q1: float, th: float, q1d: float, thd: float,
                                 xd: float, xdd: float) -> None:
    """u = -400 e12 - 20 e22 + g_1, and g_1 = 0 for both pendulums."""
    ctrl = PDGravity(model=make_model(model))
    u = ctrl.step(_state(q1, th, q1d, thd), ReferenceSample(xd, xdd, 0.0), 5e-4)
    np.testing.assert_allclose(u, -400.0 * (th - xd) - 20.0 * (thd - xdd), atol=1e-12)


def test_worked_example() -> None:
    """One step fully by hand: th = 0.05, th' = -0.3 at rest cart:
    PDDZ: -200*0.05 - 20*(-0.3) + (1/2) m l sin(0.05) 0.09 + 0.01 = -3.99 + 1.37e-5."""
    ctrl = PDDZ(model=make_model('cart_pendulum'))
    u = ctrl.step(_state(0.0, 0.05, 0.0, -0.3), ReferenceSample(0.0, 0.0, 0.0), 5e-4)
    n1 = 0.5 * 0.040691 * 0.15 * np.sin(0.05) * 0.09
    np.testing.assert_allclose(n1, 1.3727e-5, rtol=1e-3)
    np.testing.assert_allclose(u, -3.99 + n1, atol=1e-12)


@pytest.mark.parametrize('cls', [PDGravity, PDDZ])
def test_signals_add_up(cls: type) -> None:
    ctrl = cls(model=make_model('furuta'))
    u = ctrl.step(_state(1.0, 0.2, 0.5, -0.7), ReferenceSample(0.0, 0.0, 0.0), 5e-4)
    s = ctrl.signals()
    assert s['u'] == u
    np.testing.assert_allclose(s['p_term'] + s['d_term'] + s['model_term'] + s['sign_term'], u)
    assert s['e12'] == pytest.approx(0.2) and s['e22'] == pytest.approx(-0.7)
    ctrl.reset()
    assert ctrl.signals() == {}


@pytest.mark.parametrize('error_rate, sign_term', [(0.5, -0.01), (-0.5, 0.01), (0.0, 0.0)])
def test_pd_law_sign_term(error_rate: float, sign_term: float) -> None:
    out = pd_law(0.0, error_rate, 1.0, 0.0, 0.0, 0.01)
    assert out['sign_term'] == sign_term


def test_variants_defaults_are_the_printed_gains() -> None:
    assert (PDGravityGains().k_p, PDGravityGains().k_d) == (400.0, 20.0)
    assert (PDDZGains().k_p, PDDZGains().k_d, PDDZGains().k_sign) == (200.0, 20.0, 0.01)
    assert controller_class('pd_gravity') is PDGravity and controller_class('pddz') is PDDZ


@pytest.mark.parametrize('model', [None, 'pmsm'])
def test_needs_a_pendulum_model(model: str | None) -> None:
    with pytest.raises(ParameterError, match='pendulum nominal model'):
        PDDZ(model=None if model is None else make_model(model))


@pytest.mark.parametrize('cls, field, value', [(PDDZGains, 'k_p', 0.0), (PDDZGains, 'k_d', -1.0),
                                               (PDDZGains, 'k_sign', -0.01),
                                               (PDGravityGains, 'k_p', float('inf'))])
def test_invalid_gains_name_the_parameter(cls: type, field: str, value: float) -> None:
    ctrl_cls = PDDZ if cls is PDDZGains else PDGravity
    with pytest.raises(ParameterError, match=f'gains.{field}'):
        ctrl_cls(cls(**{field: value}), make_model('cart_pendulum'))


# -- scenario files ----------------------------------------------------------------------------
@pytest.mark.parametrize('name', SCENARIOS)
def test_scenario_lists_every_parameter(name: str) -> None:
    sections = load_scenario(name)
    assert set(sections['plant']) == set(plant_defaults(name))
    assert set(sections['controller']) == set(controller_defaults('pddz'))
    ctrl = sections['controller']
    assert (ctrl['controller'], ctrl['inverse'], ctrl['model'], ctrl['regulated_joint'],
            ctrl['reference.kind']) == ('pddz', 'nonsmooth', name, 1, 'setpoint')
    assert sections['run']['duration_s'] == 10.0
    build_plant(sections['plant'])
    build_control_law(ctrl)
    # The inverse assumes the true dead-zone (the paper's exact-parameter case).
    for key in ('m_p', 'b_p', 'm_n', 'b_n'):
        assert ctrl[f'deadzone.{key}'] == sections['plant'][f'deadzone.{key}']


def _pd_section(ctrl: dict) -> dict:
    return {k: v for k, v in ctrl.items() if not k.startswith('gains.')} | {
        'controller': 'pd_gravity', 'inverse': 'none', 'gains.k_p': 400.0, 'gains.k_d': 20.0}


@pytest.mark.slow
@pytest.mark.parametrize('name', SCENARIOS)
def test_both_controllers_stabilize_the_upright_pendulum(name: str) -> None:
    """10 s of each scenario with PDDZ and with PD: the angle stays within the initial 0.1 rad
    tilt, settles, and the DAC never saturates. PDDZ, compensating the dead-zone, settles closer
    to upright than PD (which limit-cycles in the band) and uses about half the effort."""
    sections = load_scenario(name)
    plant, pddz = sections['plant'], sections['controller']
    runs = {'PD': simulate(plant, _pd_section(pddz), 10.0), 'PDDZ': simulate(plant, pddz, 10.0)}
    last = {}
    for label, tr in runs.items():
        assert np.all(np.isfinite(tr.true_state)), label
        assert np.max(np.abs(tr.error)) <= 0.1 + 1e-6, label  # + encoder rounding
        assert np.max(np.abs(tr.error[len(tr.error) // 2:])) < 0.01, label
        assert np.all(np.abs(tr.voltage) < 10.0), label
        last[label] = rmse(tr.error[-2000:])
    assert last['PD'] < 5e-3
    assert last['PDDZ'] < 0.2 * last['PD']
    assert rmse(runs['PDDZ'].effort) < 0.6 * rmse(runs['PD'].effort)
