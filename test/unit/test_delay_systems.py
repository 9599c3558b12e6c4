"""Paper 001 time-delay plants: derivatives by hand, real powers, layout, delay wiring."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dz_control.scenario import load_scenario
from dz_plant.config import build_plant, plant_defaults
from dz_plant.deadzone import DeadZone, from_paper001
from dz_plant.errors import ParameterError
from dz_plant.integrator import rk4_step
from dz_plant.models import make_model
from dz_plant.models.base import PlantModel
from dz_plant.models.delay import (DelayExample1, DelayExample2, DelayExample2Params,
                                   real_power)
from dz_plant.sensors import SensorConfig
from dz_plant.simulator import PlantSimulator

IDEAL = SensorConfig(dac_bits=0, dac_min_v=-1e3, dac_max_v=1e3, encoder_counts_per_rev=0,
                     torque_noise_std=0.0)
finite = st.floats(-50.0, 50.0)


# -- real powers --------------------------------------------------------------------------------
@pytest.mark.parametrize('x, p, q, expected', [
    (-8.0, 1, 3, -2.0),
    (-8.0, 2, 3, 4.0),          # even numerator: the real cube root of x^2 is positive
    (8.0, 2, 3, 4.0),
    (-32.0, 7, 5, -128.0),
    (32.0, 7, 5, 128.0),
    (0.125, 5, 3, 0.03125),
    (-0.125, 5, 3, -0.03125),
    (0.0, 5, 3, 0.0),
    (-1.0, 0, 3, 1.0),
])
def test_real_power_table(x: float, p: int, q: int, expected: float) -> None:
    np.testing.assert_allclose(real_power(x, p, q), expected, rtol=1e-14, atol=1e-15)


@given(x=finite, p=st.integers(0, 9), k=st.integers(0, 4))
@settings(max_examples=80, deadline=None)
def test_real_power_parity_and_root(x: float, p: int, k: int) -> None:
    q = 2 * k + 1
    y, y_neg = real_power(x, p, q), real_power(-x, p, q)
    np.testing.assert_allclose(y_neg, -y if p % 2 else y, rtol=1e-12, atol=1e-300)
    # (x^(1/q))^q == x: the real root, never NaN for a negative base.
    np.testing.assert_allclose(real_power(x, 1, q) ** q, x, rtol=1e-12, atol=1e-12)
    assert np.isfinite(y)


@pytest.mark.parametrize('p, q', [(1, 2), (2, 0), (1, -3), (-1, 3)])
def test_real_power_rejects_even_or_invalid_denominators(p: int, q: int) -> None:
    with pytest.raises(ValueError):
        real_power(1.0, p, q)


# -- derivatives against the equations (eqs. 38 and 40), computed by hand --------------------
# Rows: t, x, x(t - tau), u, expected x'.
EXAMPLE_1 = [
    # eta' = -2 + 0.25; x1' = -1 + 8^(5/3) = -1 + 32; x2' = 0.7 + (-1)^(7/5) + 0.3 sin 0.
    (0.0, [2.0, 0.5, -1.0], [0.0, 8.0, 0.0], 0.7, [-1.75, 31.0, -0.3]),
    # eta' = 1 - 1; x1' = 32 + (-1/8)^(5/3) = 32 - 1/32; x2' = -1 + 32^(7/5) + 0.3 sin(pi/2).
    (math.pi / 2, [-1.0, -2.0, 32.0], [5.0, -0.125, 7.0], -1.0, [0.0, 31.96875, 127.3]),
    # At the origin only the disturbance acts: 0.3 sin(pi/6) = 0.15.
    (math.pi / 6, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.0, [0.0, 0.0, 0.15]),
    # The delayed x1 enters, the current x1 does not: x1' = 0 + 0 (x1(t - tau) = 0).
    (0.0, [0.0, 5.0, 0.0], [0.0, 0.0, 0.0], 0.0, [2.5, 0.0, 0.0]),
]
EXAMPLE_2 = [
    # eta' = -2 + (1)(-1)/2; x1' = 2 + (-1)^(1/3) |-8|^(2/3) = 2 - 4;
    # x2' = 3 - 5 sin(-1) - 2 + sin(pi/2); x3' = 0.5 + 20 - 15.
    (0.0, [1.0, -1.0, 2.0, 3.0], [9.0, math.pi / 2, -8.0, 1.0], 0.5,
     [-2.5, -2.0, 2.0 + 5.0 * math.sin(1.0), 5.5]),
    # x1' = 0 + (1/8)^(1/3) * 1 = 0.5; x2' = -5 sin(1/8); x3' = u.
    (1.0, [0.0, 0.125, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], -2.0,
     [0.0, 0.5, -5.0 * math.sin(0.125), -2.0]),
    # eta' = -4 + 2 * 3 / 5; x1' = x2 (x2(t - tau) = 0); x2' = -x2 - 5 sin 3 + sin(-2).
    (0.0, [2.0, 3.0, 1.0, 0.0], [0.0, -2.0, 0.0, 0.0], 0.0,
     [-2.8, 1.0, -1.0 - 5.0 * math.sin(3.0) + math.sin(-2.0), 10.0]),
]


@pytest.mark.parametrize('t, x, xd, u, expected', EXAMPLE_1)
def test_example_1_derivative(t, x, xd, u, expected) -> None:
    dx = DelayExample1().dynamics(t, np.array(x), u, np.array(xd))
    np.testing.assert_allclose(dx, expected, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize('t, x, xd, u, expected', EXAMPLE_2)
def test_example_2_derivative(t, x, xd, u, expected) -> None:
    dx = DelayExample2().dynamics(t, np.array(x), u, np.array(xd))
    np.testing.assert_allclose(dx, expected, rtol=1e-13, atol=1e-13)


def test_example_2_odd_reading_of_the_even_power() -> None:
    """With the SPEC's blanket odd reading, x2^(2/3)(t - tau) = -4 for x2 = -8: x1' = 2 + 4."""
    model = DelayExample2(DelayExample2Params(odd_even_powers=True))
    t, x, xd, u, expected = EXAMPLE_2[0]
    dx = model.dynamics(t, np.array(x), u, np.array(xd))
    np.testing.assert_allclose(dx, [expected[0], 6.0, *expected[2:]], rtol=1e-13)


@pytest.mark.parametrize('model, table', [(DelayExample1(), EXAMPLE_1),
                                          (DelayExample2(), EXAMPLE_2)])
def test_batch_axes_match_rowwise_evaluation(model: PlantModel, table) -> None:
    t = 0.3
    x = np.array([row[1] for row in table])
    xd = np.array([row[2] for row in table])
    u = np.array([row[3] for row in table])
    batch = model.dynamics(t, x, u, xd)
    rows = np.array([model.dynamics(t, x[i], u[i], xd[i]) for i in range(len(table))])
    np.testing.assert_allclose(batch, rows, rtol=1e-15)
    # A scalar effort broadcasts over the batch; a (2, k, n) batch keeps its shape.
    assert model.dynamics(t, x, 0.0, xd).shape == x.shape
    stacked = np.stack([x, x])
    assert model.dynamics(t, stacked, 0.0, np.stack([xd, xd])).shape == stacked.shape


@pytest.mark.parametrize('cls', [DelayExample1, DelayExample2])
def test_dynamics_needs_the_delayed_state(cls: type[PlantModel]) -> None:
    model = cls()
    with pytest.raises(ValueError, match='x_delayed'):
        model.dynamics(0.0, model.default_initial_state(), 0.0)


# -- layout and registry ------------------------------------------------------------------------
@pytest.mark.parametrize('name, cls, tau, x0', [
    ('delay_example_1', DelayExample1, 0.2, [2.0, 0.5, -2.0]),
    ('delay_example_2', DelayExample2, 0.5, [1.0, 0.5, -0.5, 0.0]),
])
def test_layout_hides_eta_and_publishes_states(name, cls, tau, x0) -> None:
    model = make_model(name)
    assert type(model) is cls and model.name == name
    assert model.delay_s == tau
    np.testing.assert_array_equal(model.default_initial_state(), x0)
    n = model.n_states - 1
    assert model.state_names[0] == 'eta' and 'eta' not in model.joint_names
    assert model.joint_names == tuple(f'x{i + 1}' for i in range(n))
    assert model.joint_kinds == ('state',) * n
    assert model.position_index == tuple(range(1, n + 1))
    assert model.velocity_index == (None,) * n
    assert model.joint_velocities(np.array(x0)) is None
    assert model.effort_unit == '1'
    assert model.joint_names[model.actuated_joint] == f'x{n}'  # u(v) enters the x_n equation
    np.testing.assert_array_equal(model.joint_positions(np.array(x0)), x0[1:])
    assert plant_defaults(name)['initial_state'].default == x0
    assert plant_defaults(name)['physics.delay_s'].default == tau


@pytest.mark.parametrize('cls', [DelayExample1, DelayExample2])
def test_delay_must_be_positive(cls: type[PlantModel]) -> None:
    with pytest.raises(ParameterError, match='physics.delay_s'):
        cls(cls.params_type(delay_s=0.0))


# -- the simulator's delay wiring ---------------------------------------------------------------
@dataclass(frozen=True)
class _PureDelayParams:
    delay_s: float = field(default=0.1, metadata={'min': 0.0, 'min_exclusive': True})


class _PureDelay(PlantModel):
    """``x' = x(t - tau)``: the method of steps gives polynomials, RK4 + Hermite are exact."""

    name: ClassVar[str] = 'pure_delay'
    params_type: ClassVar[type] = _PureDelayParams
    state_names: ClassVar[tuple[str, ...]] = ('x',)
    joint_names: ClassVar[tuple[str, ...]] = ('x',)
    joint_kinds: ClassVar[tuple[str, ...]] = ('state',)
    position_index: ClassVar[tuple[int, ...]] = (0,)
    velocity_index: ClassVar[tuple[int | None, ...]] = (None,)

    @property
    def delay_s(self) -> float:
        return self.params.delay_s

    def dynamics(self, t, x, u, x_delayed=None):
        return x_delayed + 0.0 * x + np.asarray(u)[..., None]

    def default_initial_state(self):
        return np.array([1.0])


def _steps_solution(t: np.ndarray, tau: float) -> np.ndarray:
    """Method of steps for x' = x(t - tau), x = 1 for t <= 0, on [0, 3 tau]."""
    r1, r2 = np.clip(t - tau, 0.0, None), np.clip(t - 2 * tau, 0.0, None)
    return 1.0 + t + r1 ** 2 / 2 + r2 ** 3 / 6


@pytest.mark.parametrize('substeps', [1, 3])
def test_simulator_feeds_the_delayed_state(substeps: int) -> None:
    tau, dt = 0.1, 0.004  # tau on the substep grid, so the kinks at tau, 2 tau are grid points
    dz = DeadZone(m_p=1.0, b_p=0.1, m_n=1.0, b_n=-0.1)
    sim = PlantSimulator(_PureDelay(), dz, dt=dt, substeps=substeps, sensors=IDEAL)
    states = [sim.state[0]]
    for _ in range(int(round(3 * tau / dt))):
        sim.step(0.0)  # inside the band: u = 0
        states.append(sim.state[0])
    t = np.arange(len(states)) * dt
    np.testing.assert_allclose(states, _steps_solution(t, tau), rtol=1e-12)


@pytest.mark.parametrize('scenario', ['delay_example_1', 'delay_example_2'])
def test_simulator_step_before_tau_uses_the_constant_history(scenario: str) -> None:
    """One sample of the real plant equals RK4 with x(t - tau) = x(0) and the held u(v)."""
    _, sim = build_plant(load_scenario(scenario)['plant'])
    x0 = sim.state
    v = 3.0
    sim.step(v)
    model, dz = sim.model, sim.deadzone
    v_dac = float(sim.dac.convert(v)[0])

    def f(s: float, y: np.ndarray) -> np.ndarray:
        return model.dynamics(s, y, float(dz(v_dac, s)), x0)

    np.testing.assert_allclose(sim.state, rk4_step(f, 0.0, x0, sim.dt), rtol=1e-14)
    # The 'state' joints are not quantized: the measurement is the true state.
    np.testing.assert_array_equal(sim.measure().position, sim.state[1:])


# -- the scenario files' dead-zone is the paper's -----------------------------------------------
@pytest.mark.parametrize('scenario, b, amp', [('delay_example_1', 0.4, 0.1),
                                              ('delay_example_2', 0.5, 1.0)])
@given(t=st.floats(0.0, 20.0), v=st.floats(-5.0, 5.0))
@settings(max_examples=40, deadline=None)
def test_scenario_deadzone_is_paper_001s(scenario: str, b: float, amp: float, t: float,
                                         v: float) -> None:
    """b_r(t) = b + amp sin t, b_l(t) = b - amp sin t, m = 1; DZ of eq. 2 written directly."""
    _, sim = build_plant(load_scenario(scenario)['plant'])
    b_r, b_l = b + amp * math.sin(t), b - amp * math.sin(t)
    expected = (v - b_r) if v >= b_r else (v + b_l) if v <= -b_l else 0.0
    np.testing.assert_allclose(sim.deadzone(v, t), expected, atol=1e-12)
    ref = from_paper001(1.0, b, b, amp, -amp)
    np.testing.assert_allclose(sim.deadzone(v, t), ref(v, t), atol=1e-15)


def test_a_history_too_short_for_the_delay_is_a_named_error() -> None:
    """The plant kernel reports a delay read the ring no longer holds; the simulator raises
    SimulationError (exit 1, 'simulation failed'), never a wrong state silently."""
    from dz_plant.errors import SimulationError, exit_code
    from dz_plant.kernels.plant import C_TAU
    _, sim = build_plant(load_scenario('delay_example_1')['plant'])
    sim.c[C_TAU] *= 10.0  # reads 10 tau back, beyond the ring sized for tau
    with pytest.raises(SimulationError, match='delay history') as err:
        for _ in range(int(3.0 / sim.dt)):
            sim.step(0.0)
    assert exit_code(err.value) == 1
