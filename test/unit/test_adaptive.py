"""ARC/AFRC of paper 002 (dz_control/controllers/adaptive.py) against its equations."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dz_control.controllers import MeasuredState, controller_class
from dz_control.controllers.adaptive import (AFRC, ARC, AdaptiveRobust, AdaptiveRobustGains,
                                             fuzzy_basis, project)
from dz_control.reference import ReferenceSample
from dz_control.scenario import load_scenario
from dz_control.simulate import simulate
from dz_plant.errors import ParameterError
from dz_plant.models import make_model

DT = 5e-4


def _state(x1: float, x2: float) -> MeasuredState:
    return MeasuredState(0.0, np.array([x1]), np.array([x2]))


# -- fuzzy basis ---------------------------------------------------------------------------

def _memberships(z: float) -> list[float]:
    """Eq. 45 written out: mu_i(z) = exp(-(0.1 z - (i - 4))^2 / (2 * 0.4247^2)), i = 1..7."""
    return [math.exp(-(0.1 * z - (i - 4)) ** 2 / (2 * 0.4247 ** 2)) for i in range(1, 8)]


@pytest.mark.parametrize('z', [0.0, -0.01, 0.3, 5.0, -12.5, 20.0, 29.0, -31.0])
def test_fuzzy_basis_is_normalized_memberships(z: float) -> None:
    mu = _memberships(z)
    xi = fuzzy_basis(z)
    assert xi.shape == (7,)
    np.testing.assert_allclose(xi, np.array(mu) / sum(mu), atol=1e-12)
    np.testing.assert_allclose(xi.sum(), 1.0, atol=1e-12)


@given(st.floats(-1e6, 1e6))
def test_fuzzy_basis_is_a_partition_of_unity_everywhere(z: float) -> None:
    xi = fuzzy_basis(z)
    assert np.all(np.isfinite(xi)) and np.all(xi >= 0.0)
    np.testing.assert_allclose(xi.sum(), 1.0, atol=1e-12)
    np.testing.assert_allclose(fuzzy_basis(-z), xi[::-1], atol=1e-12)  # symmetric centres


def test_fuzzy_basis_far_out_is_the_outer_rule() -> None:
    # All memberships underflow at |z| = 1e4; the nearest (outer) rule must take the weight.
    np.testing.assert_allclose(fuzzy_basis(1e4), np.eye(7)[6], atol=1e-12)
    np.testing.assert_allclose(fuzzy_basis(-1e4), np.eye(7)[0], atol=1e-12)


# -- projection ----------------------------------------------------------------------------

@pytest.mark.parametrize(('theta', 'update', 'expected'), [
    (0.06, 1.0, 0.0),     # at the upper bound, pointing out: frozen
    (0.06, -1.0, -1.0),   # at the upper bound, pointing in: free
    (0.02, -1.0, 0.0),    # at the lower bound, pointing out: frozen
    (0.02, 1.0, 1.0),
    (0.04, 1.0, 1.0),     # inside: free
    (0.04, -1.0, -1.0),
    (0.07, 1.0, 0.0),     # beyond a bound counts as at it
])
def test_projection_table(theta: float, update: float, expected: float) -> None:
    assert float(project(theta, update, 0.02, 0.06)) == expected


_measurements = st.tuples(st.floats(-1.0, 1.0), st.floats(-5.0, 5.0), st.floats(-1.0, 1.0),
                          st.floats(-5.0, 5.0), st.floats(-50.0, 50.0))


@settings(max_examples=60, deadline=None)
@given(steps=st.lists(_measurements, min_size=1, max_size=40),
       rate=st.floats(1e-3, 1e4), dt=st.floats(1e-5, 1e-1))
def test_projection_keeps_estimates_inside_bounds(steps: list, rate: float, dt: float) -> None:
    gains = AdaptiveRobustGains(gamma=(rate, rate, rate))
    ctrl = AFRC(gains)
    lo, hi = np.array(gains.theta_min), np.array(gains.theta_max)
    for x1, x2, xd, dxd, ddxd in steps:
        ctrl.step(_state(x1, x2), ReferenceSample(xd, dxd, ddxd), dt)
        assert np.all(ctrl.theta_hat >= lo) and np.all(ctrl.theta_hat <= hi)
        s = ctrl.signals()
        assert lo[0] <= s['theta_hat_1'] <= hi[0]


# -- one step by hand ----------------------------------------------------------------------

def _hand_step(gains: AdaptiveRobustGains, fuzzy: bool, x1: float, x2: float,
               ref: ReferenceSample) -> dict[str, float]:
    """Eqs. 20-46 for one sample, written out without the controller's code."""
    g = gains
    e = x1 - ref.position
    de = x2 - ref.velocity
    z = de + g.k_z * e
    x2eq = ref.velocity - g.k_z * e
    dx2eq = ref.acceleration - g.k_z * de
    phi = [-dx2eq, -x2, 1.0]
    th = list(g.theta_0)
    u_a = -g.k_a * z - sum(t * p for t, p in zip(th, phi))
    mu = _memberships(z)
    xi = [m / sum(mu) for m in mu]
    xi_norm = math.sqrt(sum(x * x for x in xi))
    psi = xi_norm ** 2 / (4 * g.beta_f ** 2)
    u_f = -g.lambda_0 * psi * z if fuzzy else 0.0
    span = math.sqrt(sum((a - b) ** 2 for a, b in zip(g.theta_max, g.theta_min)))
    m_d = xi_norm * math.sqrt(1 + x1 ** 2 + x2eq ** 2) + 1
    h_r = span * math.sqrt(sum(p * p for p in phi)) + g.b_d * m_d
    k_r = h_r ** 2 / (4 * g.eps)
    if g.robust_gain_limit > 0:
        k_r = min(k_r, g.robust_gain_limit)
    u_r = -k_r * z
    new_th = []
    for i in range(3):
        upd = g.gamma[i] * phi[i] * z
        if (th[i] >= g.theta_max[i] and upd > 0) or (th[i] <= g.theta_min[i] and upd < 0):
            upd = 0.0
        new_th.append(min(max(th[i] + DT * upd, g.theta_min[i]), g.theta_max[i]))
    lam = g.lambda_0 + (DT * g.k_f * (psi * z * z - g.gamma_f * 0.0) if fuzzy else 0.0)
    if fuzzy and g.fuzzy_gain_limit > 0:
        lam = min(lam, g.fuzzy_gain_limit)
    return {'u': u_a + u_f + u_r, 'u_a': u_a, 'u_f': u_f, 'u_r': u_r, 'z': z,
            'theta_1': new_th[0], 'theta_2': new_th[1], 'theta_3': new_th[2], 'lambda': lam}


# e = 4e-5 rad, e' = -0.05 rad/s: z = -0.01, x2eq' = 49 rad/s^2, phi = [-49, -0.2, 1].
_X1, _X2 = 0.1, 0.2
_REF = ReferenceSample(0.1 - 4e-5, 0.25, -1.0)


@pytest.mark.parametrize('cls', [ARC, AFRC])
@pytest.mark.parametrize('gains', [
    AdaptiveRobustGains(),                                    # printed values
    AdaptiveRobustGains(robust_gain_limit=40.0),              # the scenario's cap
    AdaptiveRobustGains(fuzzy_gain_limit=1.5),                # lambda_hat capped at lambda_0
    AdaptiveRobustGains(theta_0=(0.06, 1.0, -0.1)),           # at bounds: 1 and 3 freeze
], ids=['printed', 'capped', 'fuzzy-capped', 'at-bounds'])
def test_step_matches_hand_computation(cls: type[AdaptiveRobust],
                                       gains: AdaptiveRobustGains) -> None:
    ctrl = cls(gains)
    u = ctrl.step(_state(_X1, _X2), _REF, DT)
    want = _hand_step(gains, cls.fuzzy, _X1, _X2, _REF)
    s = ctrl.signals()
    np.testing.assert_allclose(u, want['u'], rtol=1e-12, atol=1e-12)
    for key in ('u_a', 'u_f', 'u_r', 'z'):
        np.testing.assert_allclose(s[key], want[key], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(ctrl.theta_hat, [want['theta_1'], want['theta_2'],
                                                want['theta_3']], rtol=0, atol=1e-15)
    np.testing.assert_allclose(ctrl.lambda_hat, want['lambda'], rtol=0, atol=1e-15)
    # The printed robust gain at this 0.05 rad/s velocity error is ~2400 N m s/rad.
    if gains.robust_gain_limit == 0.0:
        assert -s['u_r'] / s['z'] > 1000.0
    else:
        np.testing.assert_allclose(-s['u_r'] / s['z'], gains.robust_gain_limit, rtol=1e-12)


def test_fuzzy_gain_cap_bounds_lambda_hat_where_the_leakage_alone_lets_it_wind_up() -> None:
    """A velocity error of -40 rad/s held for 2 s (z = -40, the size a late realtime loop
    reached): the paper's law lets lambda_hat climb toward lambda_0 + psi_f z^2 / gamma_f
    (hundreds); the cap holds it at 10, and the fuzzy gain on z with it."""
    ref = ReferenceSample(0.1, 40.25, 0.0)  # e = 0, e' = -40 rad/s: z = -40
    free, capped = AFRC(), AFRC(AdaptiveRobustGains(fuzzy_gain_limit=10.0))
    for _ in range(int(2.0 / DT)):
        free.step(_state(_X1, _X2), ref, DT)
        capped.step(_state(_X1, _X2), ref, DT)
    assert free.lambda_hat > 100.0, free.lambda_hat
    assert capped.lambda_hat == 10.0
    capped.step(_state(_X1, _X2), ref, DT)
    s = capped.signals()
    assert abs(s['u_f'] / s['z']) <= 10.0  # lambda_hat psi_f, psi_f <= 1 here


def test_fuzzy_gain_cap_is_off_at_zero_and_leaves_a_nominal_run_bitwise() -> None:
    """The cap binds only above it: at the nominal lambda_hat (1.5) the capped law is the
    paper's, bit for bit."""
    a, b = AFRC(), AFRC(AdaptiveRobustGains(fuzzy_gain_limit=10.0))
    for _ in range(200):
        assert a.step(_state(_X1, _X2), _REF, DT) == b.step(_state(_X1, _X2), _REF, DT)
    assert a.lambda_hat == b.lambda_hat < 10.0


def test_at_bounds_case_freezes_outward_components() -> None:
    ctrl = AFRC(AdaptiveRobustGains(theta_0=(0.06, 1.0, -0.1)))
    ctrl.step(_state(_X1, _X2), _REF, DT)
    # Gamma phi z = [+0.049, +0.007, -0.002]: 1 is at its max going up, 3 at its min going down.
    assert ctrl.theta_hat[0] == 0.06 and ctrl.theta_hat[2] == -0.1
    assert ctrl.theta_hat[1] > 1.0


def test_arc_is_afrc_without_the_fuzzy_term() -> None:
    arc, afrc = ARC(), AFRC()
    ua = arc.step(_state(_X1, _X2), _REF, DT)
    uf = afrc.step(_state(_X1, _X2), _REF, DT)
    np.testing.assert_allclose(uf - ua, afrc.signals()['u_f'], atol=1e-12)
    assert arc.signals()['u_f'] == 0.0 and afrc.signals()['u_f'] != 0.0
    assert arc.lambda_hat == arc.params.lambda_0
    np.testing.assert_array_equal(arc.theta_hat, afrc.theta_hat)
    assert controller_class('arc') is ARC and controller_class('afrc') is AFRC
    assert ARC.params_type is AFRC.params_type


def test_effort_limit_clips_and_reset_restores() -> None:
    ctrl = AFRC(AdaptiveRobustGains(effort_limit=1.0))
    assert ctrl.step(_state(_X1, _X2), _REF, DT) == 1.0
    assert ctrl.step(_state(-_X1, -_X2), ReferenceSample(-_REF.position, -0.25, 1.0), DT) == -1.0
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.theta_hat, ctrl.params.theta_0)
    assert ctrl.lambda_hat == ctrl.params.lambda_0


@pytest.mark.parametrize(('kwargs', 'name'), [
    (dict(theta_min=(0.02, 1.0, 0.1), theta_max=(0.06, 3.0, -0.1)), r'gains\.theta_min\[2\]'),
    (dict(theta_0=(0.1, 1.5, 0.0)), r'gains\.theta_0\[0\]'),
    (dict(gamma=(0.1, -3.5, 0.2)), r'gains\.gamma'),
    (dict(gamma=(0.1, 3.5)), r'gains\.gamma'),
    (dict(theta_max=(0.06, float('nan'), 0.1)), r'gains\.theta_max'),
])
def test_invalid_vector_gains_raise(kwargs: dict, name: str) -> None:
    with pytest.raises(ParameterError, match=name):
        AdaptiveRobustGains(**kwargs)


@pytest.mark.parametrize(('field', 'value'), [('k_z', 0.0), ('eps', -1.0), ('beta_f', 0.0),
                                               ('b_d', -0.1), ('robust_gain_limit', -1.0)])
def test_invalid_scalar_gains_raise(field: str, value: float) -> None:
    with pytest.raises(ParameterError, match=rf'gains\.{field}'):
        AFRC(dataclasses.replace(AdaptiveRobustGains(), **{field: value}))


# -- discrete-time stability of the capped loop --------------------------------------------

def _spectral_radius(gain: float, theta_1: float, k_z: float, inertia: float = 0.045,
                     dt: float = DT) -> float:
    """Linearized loop: ZOH double integrator, backward-difference velocity, no delay.

    Near the trajectory u = -(K + theta_1 k_z) e' - K k_z e (theta_hat_2 x2 cancels B); state
    [e_k, e'_k (true), e_{k-1}].
    """
    a = np.array([[1.0, dt], [0.0, 1.0]])
    b = np.array([dt * dt / (2 * inertia), dt / inertia])
    kd = gain + theta_1 * k_z
    f = np.array([-gain * k_z - kd / dt, 0.0, kd / dt])
    m = np.zeros((3, 3))
    m[:2, :2] = a
    m[:2, :] += np.outer(b, f)
    m[2, 0] = 1.0
    return float(max(abs(np.linalg.eigvals(m))))


def test_robust_gain_cap_keeps_the_2khz_loop_stable() -> None:
    ctrl = load_scenario('pmsm')['controller']
    g = AdaptiveRobustGains()
    cap = ctrl['gains.robust_gain_limit']
    # Largest total gain on z: k_a + lambda psi_f (psi_f <= 1/(4 beta_f^2)) + the capped k_r,
    # with lambda_hat allowed to double its nominal.
    worst = g.k_a + 2 * g.lambda_0 / (4 * g.beta_f ** 2) + cap
    for theta_1 in (g.theta_min[0], g.theta_max[0]):
        assert _spectral_radius(worst, theta_1, ctrl['gains.k_z']) < 1.0
    # Without the cap a robust gain of ~100 (h_r ~ 20, i.e. |k_z e'| ~ 10) already diverges.
    assert _spectral_radius(100.0, g.theta_max[0], g.k_z) > 1.0


# -- the closed loop (offline, no ROS) -----------------------------------------------------

@pytest.fixture(scope='module')
def pmsm() -> dict:
    return load_scenario('pmsm')


def test_c4_tracks_within_2e4_rad_over_2s(pmsm: dict) -> None:
    params = dict(pmsm['controller'], controller='afrc', inverse='smooth')
    trace = simulate(pmsm['plant'], params, 2.0)
    rmse = float(np.sqrt(np.mean(trace.error ** 2)))
    assert rmse < 2e-4, rmse
    for i, name in enumerate(('theta_hat_1', 'theta_hat_2', 'theta_hat_3')):
        lo = pmsm['controller']['gains.theta_min'][i]
        hi = pmsm['controller']['gains.theta_max'][i]
        assert np.all((trace.signals[name] >= lo) & (trace.signals[name] <= hi))
    assert np.all(np.isfinite(trace.signals['lambda_hat']))


def test_printed_gains_diverge_at_2khz(pmsm: dict) -> None:
    # Documents why config/pmsm.yaml caps the robust gain: the printed law without a cap
    # leaves the discrete stability region within a fraction of a second.
    params = dict(pmsm['controller'], **{'gains.robust_gain_limit': 0.0})
    trace = simulate(pmsm['plant'], params, 0.5)
    assert np.max(np.abs(trace.effort)) > 1e3


def test_model_joint_is_used() -> None:
    ctrl = AFRC(model=make_model('pmsm'))
    u = ctrl.step(_state(_X1, _X2), _REF, DT)
    np.testing.assert_allclose(u, _hand_step(AdaptiveRobustGains(), True, _X1, _X2, _REF)['u'],
                               rtol=1e-12)
