"""The PMSM plant of paper 002 (SPEC section 2) as sampled by PlantSimulator, and its sensors."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dz_plant.deadzone import DeadZone
from dz_plant.kernels.plant import S_EFFORT
from dz_plant.models.pmsm import PMSM, PMSMParams, pmsm_unstructured_torque
from dz_plant.sensors import Dac, SensorConfig
from dz_plant.simulator import PlantSimulator

J, B = 0.045, 2.16
DT = 5e-4
IDEAL = SensorConfig(dac_min_v=-1e6, dac_max_v=1e6, dac_bits=0, encoder_counts_per_rev=0,
                     torque_noise_std=0.0)
LINEAR = PMSMParams(friction_enabled=False, cogging_enabled=False, disturbance_enabled=False)


#: A dead-zone that passes the voltage through as torque (1 N m/V): the breakpoints are the
#: smallest doubles, so ``1 * (v - b_p) == v`` for every representable command.
_BYPASS = DeadZone(m_p=1.0, b_p=5e-324, m_n=1.0, b_n=-5e-324)


def _analytic(t: np.ndarray, u: float, w0: float) -> tuple[np.ndarray, np.ndarray]:
    """J w' = u - B w, theta' = w from rest at theta = 0 with w(0) = w0."""
    a = B / J
    w_inf = u / B
    w = w_inf + (w0 - w_inf) * np.exp(-a * t)
    theta = w_inf * t + (w0 - w_inf) * (1.0 - np.exp(-a * t)) / a
    return theta, w


@pytest.mark.parametrize(('u', 'w0'), [(1.0, 0.0), (-2.5, 0.0), (0.3, 0.5), (0.0, -1.0)])
def test_step_response_matches_the_analytic_solution(u: float, w0: float) -> None:
    sim = PlantSimulator(PMSM(LINEAR), _BYPASS, dt=DT, sensors=IDEAL,  # type: ignore[arg-type]
                         initial_state=[0.0, w0])
    n = 2000  # 1 s, about 48 time constants J/B
    states, positions = [], []
    for _ in range(n):
        sim.step(u)
        states.append(sim.state)
        positions.append(sim.measure().position[0])
    t = DT * np.arange(1, n + 1)
    theta, w = _analytic(t, u, w0)
    states = np.array(states)
    # RK4 with B dt / J = 0.024: local error ~ (0.024)^5, far below these tolerances.
    np.testing.assert_allclose(states[:, 0], theta, atol=1e-9)
    np.testing.assert_allclose(states[:, 1], w, atol=1e-9)
    np.testing.assert_allclose(positions, theta, atol=1e-9)  # ideal encoder


def test_dead_zone_blocks_small_commands_and_passes_large_ones() -> None:
    dz = DeadZone(36.65, 0.082, 38.54, -0.063)
    sim = PlantSimulator(PMSM(LINEAR), dz, dt=DT, sensors=IDEAL)
    for _ in range(100):
        sim.step(0.08)  # inside the band: no torque, the rotor stays at rest
    np.testing.assert_allclose(sim.state, [0.0, 0.0], atol=0.0)
    sim.step(0.5)
    np.testing.assert_allclose(sim.measure().effort[0], 36.65 * (0.5 - 0.082), atol=1e-12)


@pytest.mark.parametrize(('theta', 'omega', 't'), [(0.0, 0.0, 0.0), (0.1, 0.02, 0.3),
                                                    (-0.2, -0.5, 1.1), (0.3, 2.0, 2.5)])
def test_unstructured_torque_formula(theta: float, omega: float, t: float) -> None:
    p = PMSMParams()
    friction = -(p.coulomb_friction + (p.static_friction - p.coulomb_friction)
                 * math.exp(-(omega / p.stribeck_velocity) ** 2)) * math.tanh(
                     omega / p.friction_smoothing_velocity)
    cogging = -p.cogging_amplitude * math.sin(p.cogging_periods * theta)
    dist = p.disturbance_offset + p.disturbance_amplitude * math.sin(
        2 * math.pi * p.disturbance_frequency_hz * t)
    np.testing.assert_allclose(pmsm_unstructured_torque(t, theta, omega, p),
                               friction + cogging + dist, atol=1e-12)
    np.testing.assert_allclose(pmsm_unstructured_torque(t, theta, omega, LINEAR), 0.0, atol=0.0)


# -- DAC -----------------------------------------------------------------------------------

DAC = Dac(SensorConfig())
LSB = 20.0 / 2 ** 16


@pytest.mark.parametrize(('v', 'out', 'saturated'), [
    (0.0, 0.0, False),
    (0.4 * LSB, 0.0, False),
    (0.6 * LSB, LSB, False),
    (-0.6 * LSB, -LSB, False),
    (1.0, round(1.0 / LSB) * LSB, False),
    (-10.0, -10.0, False),
    (10.0 - LSB, 10.0 - LSB, False),
    (10.0, 10.0 - LSB, True),          # the top code is v_max - lsb
    (25.0, 10.0 - LSB, True),
    (-25.0, -10.0, True),
])
def test_dac_quantization_and_saturation(v: float, out: float, saturated: bool) -> None:
    got, sat = DAC.convert(v)
    np.testing.assert_allclose(got, out, atol=1e-12)
    assert bool(sat) is saturated


@given(st.floats(-10.0, 10.0 - LSB))
def test_dac_error_is_at_most_half_an_lsb(v: float) -> None:
    got, sat = DAC.convert(v)
    assert abs(float(got) - v) <= 0.5 * LSB + 1e-12
    assert not sat


def test_simulator_applies_the_dac_output() -> None:
    sim = PlantSimulator(PMSM(LINEAR), _BYPASS, dt=DT)  # type: ignore[arg-type]
    sim.step(0.3)
    m = sim.measure()
    np.testing.assert_allclose(m.voltage, float(DAC.convert(0.3)[0]), atol=0.0)
    sim.step(50.0)
    m = sim.measure()
    assert m.saturated and m.voltage == 10.0 - LSB


# -- encoder and differenced velocity ------------------------------------------------------

def test_encoder_quantization_and_differenced_velocity() -> None:
    sensors = SensorConfig(torque_noise_std=0.0)
    q = 2 * math.pi / 2 ** 23
    sim = PlantSimulator(PMSM(LINEAR), _BYPASS, dt=DT, sensors=sensors)  # type: ignore[arg-type]
    prev = sim.measure().position[0]
    for k in range(400):
        sim.step(0.05 * math.sin(0.05 * k))
        m = sim.measure()
        pos = m.position[0]
        counts = pos / q
        np.testing.assert_allclose(counts, round(counts), atol=1e-6)   # a whole count
        assert abs(pos - sim.state[0]) <= 0.5 * q + 1e-15                 # nearest count
        np.testing.assert_allclose(m.velocity[0], (pos - prev) / DT, atol=1e-12)
        prev = pos


def test_differenced_velocity_is_the_mean_velocity_with_an_ideal_encoder() -> None:
    sim = PlantSimulator(PMSM(LINEAR), _BYPASS, dt=DT, sensors=IDEAL,  # type: ignore[arg-type]
                         initial_state=[0.0, 0.0])
    sim.step(1.0)
    sim.step(1.0)
    theta, _ = _analytic(np.array([DT, 2 * DT]), 1.0, 0.0)
    np.testing.assert_allclose(sim.measure().velocity[0], (theta[1] - theta[0]) / DT,
                               atol=1e-8)  # RK4 position error ~1e-12 rad over dt


def test_torque_noise_is_one_stream_however_it_is_drawn() -> None:
    """One draw at a time (the nodes, served from a block) and many at once (the compiled
    loops) give the seeded generator's one stream, mixed in any order and after a reset: the
    realtime plant's sensor noise is the offline run's."""
    sensors = SensorConfig(torque_noise_std=0.02, seed=3)

    def sim() -> PlantSimulator:
        return PlantSimulator(PMSM(LINEAR), _BYPASS, dt=DT, sensors=sensors)  # type: ignore[arg-type]

    want = np.random.default_rng(3).normal(0.0, 0.02, 4_500)
    one = sim()
    assert [one.torque_noise() for _ in range(4_500)] == want.tolist()
    mixed = sim()
    got = ([mixed.torque_noise() for _ in range(10)] + mixed.torque_noise(2_500).tolist()
           + [mixed.torque_noise() for _ in range(1_990)])
    assert got == want.tolist()
    mixed.reset()
    assert mixed.torque_noise() == want[0] and mixed.torque_noise(3).tolist() == want[1:4].tolist()
    effort = mixed.readings()[3][0]
    assert effort == float(mixed.s[S_EFFORT]) + want[4]
