"""Pendulum plants of paper 000: M, G, Christoffel C, Lemma 2's N, energy, sign convention."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dz_plant.deadzone import DeadZone
from dz_plant.errors import ParameterError
from dz_plant.models import make_model
from dz_plant.models.pendulum import (CartPendulum, CartPendulumParams, Furuta, FurutaParams,
                                      PendulumModel)
from dz_plant.sensors import SensorConfig
from dz_plant.simulator import PlantSimulator

MODELS = [CartPendulum, Furuta]
IDEAL = SensorConfig(dac_bits=0, encoder_counts_per_rev=0, linear_quantum_m=0.0,
                     torque_noise_std=0.0)

angles = st.floats(-np.pi, np.pi)
rates = st.floats(-5.0, 5.0)


def _cart_m(th: float) -> np.ndarray:
    p = CartPendulumParams()
    m12 = -p.pendulum_mass * p.pendulum_length * np.cos(th)
    return np.array([[p.cart_mass + p.pendulum_mass, m12],
                     [m12, p.pendulum_inertia + p.pendulum_mass * p.pendulum_length ** 2]])


def _furuta_m(th: float) -> np.ndarray:
    p = FurutaParams()
    m11 = p.arm_inertia + p.pendulum_mass * (p.arm_length ** 2
                                             + p.pendulum_length ** 2 * np.sin(th) ** 2)
    m12 = -p.pendulum_mass * p.pendulum_length * p.arm_length * np.cos(th)
    m22 = p.pendulum_inertia + p.pendulum_mass * p.pendulum_length ** 2
    return np.array([[m11, m12], [m12, m22]])


@pytest.mark.parametrize('cls, expected', [(CartPendulum, _cart_m), (Furuta, _furuta_m)])
@pytest.mark.parametrize('th', [0.0, 0.1, -0.7, 2.0, np.pi])
def test_mass_matrix_and_gravity_match_the_spec(cls: type[PendulumModel], expected,
                                                th: float) -> None:
    model = cls()
    q = np.array([0.3, th])
    np.testing.assert_allclose(model.mass_matrix(q), expected(th), atol=1e-15)
    p = model.params
    mgl = p.pendulum_mass * p.gravity * p.pendulum_length
    np.testing.assert_allclose(model.gravity(q), [0.0, -mgl * np.sin(th)], atol=1e-15)


@pytest.mark.parametrize('cls', MODELS)
@given(q1=st.floats(-3.0, 3.0), th=angles)
@settings(max_examples=40, deadline=None)
def test_gradients_are_the_derivatives(cls: type[PendulumModel], q1: float, th: float) -> None:
    """dM/dq and G = dV/dq against central differences."""
    model = cls()
    q = np.array([q1, th])
    h = 1e-6
    for i in range(2):
        dq = np.zeros(2)
        dq[i] = h
        dm = (model.mass_matrix(q + dq) - model.mass_matrix(q - dq)) / (2 * h)
        np.testing.assert_allclose(model.mass_matrix_gradient(q)[i], dm, atol=1e-8)
        dv = (model.potential(q + dq) - model.potential(q - dq)) / (2 * h)
        np.testing.assert_allclose(model.gravity(q)[i], dv, atol=1e-8)


@pytest.mark.parametrize('th, thd, xd', [(0.0, 1.0, 0.0), (0.4, -2.0, 1.5), (-1.2, 0.3, -0.7),
                                         (3.0, 4.0, 2.0)])
def test_christoffel_c_matches_hand_derivation(th: float, thd: float, xd: float) -> None:
    """Cart: only C12 = m l sin(th) th' (the printed C12 with our sign); Furuta:
    C = [[a th1', a th0' + b th1'], [-a th0', 0]], a = m1 l1^2 sin cos, b = m1 l1 L0 sin."""
    q, qd = np.array([0.0, th]), np.array([xd, thd])
    pc = CartPendulumParams()
    cart = np.array([[0.0, pc.pendulum_mass * pc.pendulum_length * np.sin(th) * thd], [0.0, 0.0]])
    np.testing.assert_allclose(CartPendulum().coriolis(q, qd), cart, atol=1e-15)
    pf = FurutaParams()
    a = pf.pendulum_mass * pf.pendulum_length ** 2 * np.sin(th) * np.cos(th)
    b = pf.pendulum_mass * pf.pendulum_length * pf.arm_length * np.sin(th)
    furuta = np.array([[a * thd, a * xd + b * thd], [-a * xd, 0.0]])
    np.testing.assert_allclose(Furuta().coriolis(q, qd), furuta, atol=1e-15)


@pytest.mark.parametrize('cls', MODELS)
@given(th=angles, qd1=rates, qd2=rates, z1=rates, z2=rates)
@settings(max_examples=60, deadline=None)
def test_m_dot_minus_2c_is_skew_symmetric(cls: type[PendulumModel], th: float, qd1: float,
                                          qd2: float, z1: float, z2: float) -> None:
    model = cls()
    q, qd = np.array([0.0, th]), np.array([qd1, qd2])
    m_dot = 2.0 * model.coriolis_bar(q, qd)
    s = m_dot - 2.0 * model.coriolis(q, qd)
    np.testing.assert_allclose(s, -s.T, atol=1e-12)
    z = np.array([z1, z2])
    assert abs(z @ s @ z) < 1e-10
    # The paper's C_bar = M'/2 gives M' - 2 C_bar = 0, and C - C_bar is skew.
    c_tilde = model.coriolis(q, qd) - model.coriolis_bar(q, qd)
    np.testing.assert_allclose(c_tilde, -c_tilde.T, atol=1e-12)
    np.testing.assert_allclose(model.coriolis_vector(q, qd), model.coriolis(q, qd) @ qd,
                               atol=1e-12)


@pytest.mark.parametrize('cls', MODELS)
@given(th=angles, qd1=rates, qd2=rates, u=st.floats(-20.0, 20.0), b1=st.floats(0.0, 2.0),
       b2=st.floats(0.0, 2.0))
@settings(max_examples=40, deadline=None)
def test_dynamics_obey_lagrange_and_lemma2(cls: type[PendulumModel], th: float, qd1: float,
                                           qd2: float, u: float, b1: float, b2: float) -> None:
    """M q'' + M' q' - dT/dq + G + B q' = [u, 0] with dT/dq by differences (independent of the
    Christoffel helper), and Lemma 2's form M q'' = -C_bar q' - N + [u, 0]."""
    names = [f.name for f in cls.params_type.__dataclass_fields__.values()
             if f.name.endswith('damping')]
    model = cls(cls.params_type(**dict(zip(names, (b1, b2)))))
    x = np.array([0.2, th, qd1, qd2])
    q, qd = x[:2], x[2:]
    qdd = model.dynamics(0.0, x, u)[2:]
    np.testing.assert_allclose(model.dynamics(0.0, x, u)[:2], qd)
    h = 1e-6
    dtdq = np.array([(model.kinetic_energy(x + h * e) - model.kinetic_energy(x - h * e)) / (2 * h)
                     for e in np.eye(4)[:2]])
    m_dot = 2.0 * model.coriolis_bar(q, qd)
    lhs = model.mass_matrix(q) @ qdd + m_dot @ qd - dtdq + model.gravity(q) + model.damping * qd
    np.testing.assert_allclose(lhs, [u, 0.0], atol=1e-7)
    lemma2 = -model.coriolis_bar(q, qd) @ qd - model.n_vector(q, qd) + np.array([u, 0.0])
    np.testing.assert_allclose(model.mass_matrix(q) @ qdd, lemma2, atol=1e-12)


@pytest.mark.parametrize('th, thd, xd', [(0.1, 0.5, 1.0), (-0.3, -2.0, 0.0), (1.0, 3.0, -2.0)])
def test_n1_matches_the_papers_lemma2_terms(th: float, thd: float, xd: float) -> None:
    """Cart: n1 = (1/2) m l sin(th) th'^2 (the paper's -(1/2) m l sin(x12) x22 with our sign and
    the dropped square); Furuta: n1 = a th0' th1' + (b/2) th1'^2 (the paper's
    m1 l1^2 sin cos x22 - (1/2) m1 l1 L0 sin x22, velocities restored, our sign)."""
    q, qd = np.array([0.0, th]), np.array([xd, thd])
    pc = CartPendulumParams()
    n1_cart = 0.5 * pc.pendulum_mass * pc.pendulum_length * np.sin(th) * thd ** 2
    np.testing.assert_allclose(CartPendulum().n_vector(q, qd)[0], n1_cart, atol=1e-15)
    pf = FurutaParams()
    a = pf.pendulum_mass * pf.pendulum_length ** 2 * np.sin(th) * np.cos(th)
    b = pf.pendulum_mass * pf.pendulum_length * pf.arm_length * np.sin(th)
    np.testing.assert_allclose(Furuta().n_vector(q, qd)[0], a * xd * thd + 0.5 * b * thd ** 2,
                               atol=1e-15)


@pytest.mark.parametrize('cls', MODELS)
def test_dynamics_accept_batch_axes(cls: type[PendulumModel]) -> None:
    model = cls()
    rng = np.random.default_rng(0)
    x = rng.normal(size=(3, 5, 4))
    u = rng.normal(size=(3, 5))
    out = model.dynamics(0.0, x, u)
    assert out.shape == (3, 5, 4)
    for i in range(3):
        for j in range(5):
            np.testing.assert_allclose(out[i, j], model.dynamics(0.0, x[i, j], u[i, j]),
                                       atol=1e-14)
    assert model.energy(x).shape == (3, 5)
    # A scalar effort broadcasts over the batch.
    np.testing.assert_allclose(model.dynamics(0.0, x, 1.5)[1, 2],
                               model.dynamics(0.0, x[1, 2], 1.5))


@pytest.mark.parametrize('cls, x0', [(CartPendulum, [0.0, 0.3, 0.5, 2.0]),
                                     (Furuta, [0.0, 0.3, 1.0, 2.0])])
def test_energy_is_conserved_without_input_and_friction(cls: type[PendulumModel],
                                                        x0: list[float]) -> None:
    """u = 0 (command 0 V inside the band) and B = 0: relative energy drift < 1e-6 over 10 s.

    The pendulum swings over the top (th' = 2 rad/s), so the Coriolis terms are exercised. Note
    energy alone does not pin C down (any C with q'^T (M'/2 - C) q' = 0 conserves it, C_bar too);
    the Lagrange test above does."""
    model = cls()
    sim = PlantSimulator(model, DeadZone(5.0, 0.1, 4.5, -0.08), dt=2e-3, substeps=2,
                         sensors=IDEAL, initial_state=x0)
    e0 = float(model.energy(sim.state))
    drift = 0.0
    for _ in range(5000):
        sim.step(0.0)
        drift = max(drift, abs(float(model.energy(sim.state)) - e0))
    assert abs(sim.state[1] - x0[1]) > 1.0, 'the test should exercise large angles'
    assert drift / abs(e0) < 1e-6


@pytest.mark.parametrize('cls', MODELS)
def test_friction_dissipates_energy(cls: type[PendulumModel]) -> None:
    names = [n for n in cls.params_type.__dataclass_fields__ if n.endswith('damping')]
    model = cls(cls.params_type(**{n: 0.05 for n in names}))
    sim = PlantSimulator(model, DeadZone(5.0, 0.1, 4.5, -0.08), dt=2e-3, sensors=IDEAL,
                         initial_state=[0.0, 0.3, 0.5, 2.0])
    energies = [float(model.energy(sim.state))]
    for _ in range(1000):
        sim.step(0.0)
        energies.append(float(model.energy(sim.state)))
    assert np.all(np.diff(energies) <= 1e-12)
    assert energies[-1] < energies[0] - 1e-3


class _PrintedSignMixin:
    """A model as printed (m12 = +(...) cos th): ours with the pendulum axis mirrored.

    ``T = diag(1, -1)`` maps our coordinates to the printed ones; ``T M(Tq) T`` negates ``m12``
    and keeps ``G`` (odd in ``th``), so the printed dynamics are ``T f(T x, u)``.
    """

    _MIRROR = np.array([1.0, -1.0, 1.0, -1.0])

    def dynamics(self, t: float, x: np.ndarray, u: float, x_delayed: None = None) -> np.ndarray:
        return self._MIRROR * super().dynamics(t, self._MIRROR * np.asarray(x), u)  # type: ignore[misc]


class _PrintedSign(_PrintedSignMixin, CartPendulum):
    """The cart pendulum with the printed m12 = +m l cos th."""


class _PrintedSignFuruta(_PrintedSignMixin, Furuta):
    """The Furuta pendulum with the printed m12 = +m1 l1 L0 cos th1."""


def _closed_loop_poles(model: PendulumModel, k_p: float, k_d: float) -> np.ndarray:
    """Poles of the linearization at the upright rest state under u = -k_p th - k_d th'."""
    def f(x: np.ndarray) -> np.ndarray:
        return model.dynamics(0.0, x, -k_p * x[1] - k_d * x[3])
    h = 1e-7
    jac = np.column_stack([(f(h * e) - f(-h * e)) / (2 * h) for e in np.eye(4)])
    return np.linalg.eigvals(jac)


@pytest.mark.parametrize('ours, printed', [(CartPendulum, _PrintedSign),
                                           (Furuta, _PrintedSignFuruta)])
@pytest.mark.parametrize('k_p, k_d', [(200.0, 20.0), (400.0, 20.0)])
def test_sign_convention_printed_gains_stabilize_upright(ours, printed, k_p: float,
                                                         k_d: float) -> None:
    """SPEC 'Sign trap': in our convention the printed law u = -K_p e12 - K_d x22 makes the
    pendulum poles stable (the cart/arm keeps a double pole at 0: its position is not fed back);
    with the printed m12 = +(...) cos th the same law has an unstable pole."""
    poles = _closed_loop_poles(ours(), k_p, k_d)
    moving = poles[np.abs(poles) > 1e-6]
    assert len(moving) == 2 and np.all(moving.real < -0.1)
    assert np.max(_closed_loop_poles(printed(), k_p, k_d).real) > 1.0


@pytest.mark.parametrize('ours, printed', [(CartPendulum, _PrintedSign),
                                           (Furuta, _PrintedSignFuruta)])
def test_sign_convention_in_simulation(ours, printed) -> None:
    """Nonlinear check of the same: 5 s from a 0.1 rad tilt with K_p = 200, K_d = 20."""
    def final_angle(model: PendulumModel) -> float:
        x = np.array([0.0, 0.1, 0.0, 0.0])
        dt = 2e-3
        for _ in range(2500):
            u = -200.0 * x[1] - 20.0 * x[3]
            f = lambda y: model.dynamics(0.0, y, u)  # noqa: E731 - held input over the step
            k1 = f(x)
            k2 = f(x + 0.5 * dt * k1)
            k3 = f(x + 0.5 * dt * k2)
            k4 = f(x + dt * k3)
            x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            if abs(x[1]) > 1.5:
                break
        return float(x[1])
    assert abs(final_angle(ours())) < 0.01
    assert abs(final_angle(printed())) > 1.0


@pytest.mark.parametrize('name, cls, joints, unit', [
    ('cart_pendulum', CartPendulum, ('cart', 'pendulum'), 'N'),
    ('furuta', Furuta, ('arm', 'pendulum'), 'N m')])
def test_registry_and_layout(name: str, cls: type, joints: tuple[str, ...], unit: str) -> None:
    model = make_model(name)
    assert type(model) is cls
    assert model.joint_names == joints and model.effort_unit == unit
    assert model.actuated_joint == 0 and model.n_states == 4
    x = np.array([1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(model.joint_positions(x), [1.0, 2.0])
    np.testing.assert_array_equal(model.joint_velocities(x), [3.0, 4.0])


@pytest.mark.parametrize('cls, field, value', [
    (CartPendulumParams, 'cart_mass', 0.0), (CartPendulumParams, 'pendulum_length', -1.0),
    (CartPendulumParams, 'cart_damping', -0.1), (FurutaParams, 'arm_length', 0.0),
    (FurutaParams, 'pendulum_inertia', float('nan'))])
def test_invalid_physics_names_the_parameter(cls: type, field: str, value: float) -> None:
    model_cls = CartPendulum if cls is CartPendulumParams else Furuta
    with pytest.raises(ParameterError, match=f'physics.{field}'):
        model_cls(cls(**{field: value}))
