"""Batch engine (dz_control/batch.py) against single runs of dz_control.simulate.simulate."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dz_control.tools.sweep import main as main_sweep
from dz_control.batch import simulate_batch
from dz_control.sweep import (Distribution, parse_distribution,
                              sweep)
from dz_control.metrics import summarize
from dz_control.scenario import select_controller
from dz_control.scenario import load_scenario
from dz_control.simulate import simulate
from dz_plant.errors import ParameterError

DURATION = 0.25  # s: 500 samples at 2 kHz, through the transient where the laws differ most

PMSM_CASES = {'C1': ('afrc', 'none'), 'C2': ('afrc', 'nonsmooth'), 'C3': ('arc', 'smooth'),
              'C4': ('afrc', 'smooth')}


def _sections(scenario: str, controller: str | None = None, inverse: str | None = None):
    s = load_scenario(scenario)
    ctrl = dict(s['controller'])
    if controller is not None:
        select_controller(ctrl, controller)
    if inverse is not None:
        ctrl['inverse'] = inverse
    return dict(s['plant']), ctrl


def _assert_same_trace(trace, batch, row: int) -> None:
    tr = batch.traces
    for key in ('error', 'effort', 'voltage', 'applied_voltage', 'torque'):
        np.testing.assert_array_equal(tr[key][row], getattr(trace, key), err_msg=key)
    for key in ('position', 'velocity', 'true_state'):
        np.testing.assert_array_equal(tr[key][row], getattr(trace, key), err_msg=key)
    np.testing.assert_array_equal(tr['t'], trace.t)


# -- N = 1 reproduces simulate bit for bit --------------------------------------------------

@pytest.mark.parametrize('case', sorted(PMSM_CASES))
def test_one_run_batch_is_simulate_pmsm(case: str) -> None:
    plant, ctrl = _sections('pmsm', *PMSM_CASES[case])
    trace = simulate(plant, ctrl, DURATION)
    batch = simulate_batch(plant, ctrl, DURATION, traces=True)
    assert batch.n == 1 and batch.samples == len(trace.t)
    _assert_same_trace(trace, batch, 0)
    want = summarize(trace.error, trace.effort, trace.voltage, 5e-4)
    for key, value in want.items():
        np.testing.assert_allclose(batch.metrics[key][0], value, rtol=1e-12, atol=1e-15,
                                   err_msg=key)


@pytest.mark.parametrize(('scenario', 'controller', 'inverse'), [
    ('cart_pendulum', 'pddz', 'nonsmooth'), ('furuta', 'pddz', 'nonsmooth'),
    ('cart_pendulum', 'pd_gravity', 'none')])
def test_one_run_batch_is_simulate_pendulum(scenario: str, controller: str, inverse: str) -> None:
    plant, ctrl = _sections(scenario, controller, inverse)
    trace = simulate(plant, ctrl, DURATION)
    batch = simulate_batch(plant, ctrl, DURATION, traces=True)
    _assert_same_trace(trace, batch, 0)


# -- per-run variations equal separate single runs ----------------------------------------

PMSM_VARIATIONS = {
    'controller.deadzone.m_p': [30.0, 36.65, 42.0],
    'controller.deadzone.b_n': [-0.05, -0.063, -0.08],
    'controller.k_dz': [50.0, 100.0, 300.0],
    'controller.gains.k_a': [0.3, 0.5, 1.0],
    'controller.gains.robust_gain_limit': [40.0, 30.0, 0.0],
    'plant.physics.inertia': [0.036, 0.045, 0.054],
    'plant.physics.coulomb_friction': [0.15, 0.2, 0.25],
    'plant.deadzone.b_p': [0.07, 0.082, 0.1],
    'plant.sensors.seed': [3.0, 7.0, 11.0],
}


@pytest.mark.parametrize('case', ['C3', 'C4'])
def test_pmsm_variations_equal_single_runs(case: str) -> None:
    plant, ctrl = _sections('pmsm', *PMSM_CASES[case])
    batch = simulate_batch(plant, ctrl, DURATION, PMSM_VARIATIONS, traces=True)
    assert batch.n == 3
    for i in range(3):
        p, c = dict(plant), dict(ctrl)
        for key, values in PMSM_VARIATIONS.items():
            node, _, name = key.partition('.')
            value = int(values[i]) if name == 'sensors.seed' else values[i]
            (p if node == 'plant' else c)[name] = value
        _assert_same_trace(simulate(p, c, DURATION), batch, i)


def test_pendulum_variations_equal_single_runs() -> None:
    plant, ctrl = _sections('cart_pendulum')
    var = {'plant.physics.pendulum_mass': [0.03, 0.05], 'controller.gains.k_p': [150.0, 250.0],
           'controller.gains.k_sign': [0.0, 0.05], 'plant.deadzone.m_n': [4.0, 5.0]}
    batch = simulate_batch(plant, ctrl, DURATION, var, traces=True)
    for i in range(2):
        p, c = dict(plant), dict(ctrl)
        p['sensors.seed'] = plant.get('sensors.seed', 0) + i  # the default per-run seed
        for key, values in var.items():
            node, _, name = key.partition('.')
            (p if node == 'plant' else c)[name] = values[i]
        _assert_same_trace(simulate(p, c, DURATION), batch, i)


def test_default_seeds_follow_the_run_index() -> None:
    plant, ctrl = _sections('pmsm')
    batch = simulate_batch(plant, ctrl, 0.01, n=2, traces=True)
    second = simulate({**plant, 'sensors.seed': 1}, ctrl, 0.01)
    np.testing.assert_array_equal(batch.traces['torque'][1], second.torque)
    assert not np.array_equal(batch.traces['torque'][0], batch.traces['torque'][1])


def test_metrics_without_traces_match_traces() -> None:
    plant, ctrl = _sections('pmsm')
    var = {'plant.physics.inertia': [0.04, 0.05]}
    a = simulate_batch(plant, ctrl, 0.1, var)
    b = simulate_batch(plant, ctrl, 0.1, var, traces=True)
    for key in a.metrics:
        np.testing.assert_array_equal(a.metrics[key], b.metrics[key])
    assert a.traces is None and not a.diverged.any()


# -- errors ----------------------------------------------------------------------------------

@pytest.mark.parametrize(('variations', 'match'), [
    ({'physics.inertia': [0.04]}, 'must start with plant. or controller.'),
    ({'plant.rate_hz': [1000.0]}, 'unsupported variation'),
    ({'controller.inverse': [1.0]}, 'unsupported variation'),
    ({'plant.physics.inertia': [0.04, 0.05], 'controller.k_dz': [10.0]}, 'same length'),
    ({'plant.physics.inertia': [0.04, -0.05]}, r'plant run 1: physics.inertia must be'),
    ({'controller.deadzone.m_p': [0.0]}, r'controller run 0: deadzone.m_p must be > 0'),
    ({'controller.gains.k_z': [float('nan')]}, 'must be finite'),
    ({'plant.physics.bogus': [1.0]}, 'plant run 0'),
])
def test_bad_variations_name_the_parameter(variations: dict, match: str) -> None:
    plant, ctrl = _sections('pmsm')
    with pytest.raises(ParameterError, match=match):
        simulate_batch(plant, ctrl, 0.01, variations)


def test_every_controller_runs_in_a_batch() -> None:
    """Backstepping on a delay plant too: each run is the single run of its parameters."""
    plant, ctrl = _sections('delay_example_1')
    batch = simulate_batch(plant, ctrl, 0.05, {'controller.gains.theta': [2.0 / 3.0, 0.5]},
                           traces=True)
    single = simulate(plant, {**ctrl, 'gains.theta': 0.5}, 0.05)
    np.testing.assert_array_equal(batch.traces['voltage'][1], single.voltage)
    assert not batch.diverged.any() and batch.compiled   # a built-in: the parallel loop


# -- Monte Carlo -----------------------------------------------------------------------------

@pytest.mark.parametrize(('text', 'kind', 'a', 'b'), [
    ('rel:-0.2:0.2', 'rel', -0.2, 0.2), ('uniform:0.04:0.05', 'uniform', 0.04, 0.05),
    ('normal:0.045:0.002', 'normal', 0.045, 0.002)])
def test_parse_distribution(text: str, kind: str, a: float, b: float) -> None:
    assert parse_distribution(text) == Distribution(kind, a, b)


@pytest.mark.parametrize('text', ['rel:0.2:-0.2', 'gamma:1:2', 'rel:x:1', 'rel:0.1',
                                  'normal:0:-1'])
def test_bad_distribution_is_refused(text: str) -> None:
    with pytest.raises(ParameterError):
        parse_distribution(text)


def test_sweep_draws_stats_and_chunking() -> None:
    dists = {'controller.deadzone.b_p': 'rel:-0.2:0.2', 'plant.physics.inertia': 'rel:-0.1:0.1'}
    a = sweep('pmsm', dists, 7, seed=4, duration_s=0.05, chunk=3)
    b = sweep('pmsm', dists, 7, seed=4, duration_s=0.05, chunk=10)
    for key in a.metrics:
        np.testing.assert_array_equal(a.metrics[key], b.metrics[key])
    bp = a.draws['controller.deadzone.b_p']
    assert np.all((bp >= 0.082 * 0.8) & (bp <= 0.082 * 1.2)) and len(np.unique(bp)) == 7
    rmse = a.metrics['tracking_rmse']
    assert a.stats['tracking_rmse']['median'] == pytest.approx(float(np.median(rmse)))
    assert a.stats['tracking_rmse']['max'] == float(rmse.max())
    assert a.stats['tracking_rmse']['p5'] == pytest.approx(float(np.percentile(rmse, 5)))
    # Run 2 of the sweep is the single run with its drawn parameters and seed 0 + 2.
    plant, ctrl = _sections('pmsm')
    plant.update({'physics.inertia': float(a.draws['plant.physics.inertia'][2]),
                  'sensors.seed': 2})
    ctrl['deadzone.b_p'] = float(bp[2])
    trace = simulate(plant, ctrl, 0.05)
    want = summarize(trace.error, trace.effort, trace.voltage, 5e-4)['tracking_rmse']
    assert math.isclose(rmse[2], want, rel_tol=1e-12)


def test_main_sweep_writes_json(tmp_path, capsys) -> None:
    out = tmp_path / 'sweep.json'
    code = main_sweep(['pmsm', '-n', '4', '--duration', '0.02', '--deadzone-error', '0.2',
                       '--vary', 'plant.physics.coulomb_friction=uniform:0.1:0.3',
                       '--json', str(out)])
    assert code == 0
    data = json.loads(out.read_text())
    assert data['n'] == 4 and set(data['stats']['tracking_rmse']) >= {'median', 'p5', 'p95',
                                                                       'max'}
    assert len(data['runs']['metrics']['tracking_rmse']) == 4
    assert 'controller.deadzone.m_n' in data['distributions']
    assert 'tracking_rmse' in capsys.readouterr().out


def test_main_sweep_reports_bad_parameters(capsys) -> None:
    assert main_sweep(['pmsm', '-n', '2', '--vary', 'plant.physics.inertia=rel:1:0']) == 2
    assert 'low <= high' in capsys.readouterr().err


def test_a_python_controller_runs_in_a_batch_group_run_by_run() -> None:
    """A controller without a kernel (a plug-in written in Python) runs sample by sample in
    the batch engine's group, with the same figures as its single run."""
    from dataclasses import dataclass

    from dz_control.batch import _run_group
    from dz_control.config import ControlLaw
    from dz_control.controllers.base import Controller
    from dz_control.inverse import DeadZoneEstimate
    from dz_control.reference import MultiSine
    from dz_control.simulate import closed_loop
    from dz_plant.config import build_plant

    @dataclass(frozen=True)
    class Gains:
        k_p: float = 50.0

    class PythonP(Controller):
        name = 'python_p'
        params_type = Gains

        def reset(self) -> None:
            pass

        def step(self, state, ref, dt):
            return -self.params.k_p * (state.position[0] - ref.position)

    plant, _ = _sections('pmsm')

    def run():
        _, sim = build_plant(plant)
        return sim, ControlLaw(PythonP(None, sim.model), 'smooth', DeadZoneEstimate(), 100.0,
                               MultiSine())

    sim, law = run()
    assert not law.compiled
    gone, figures, traced = _run_group([run(), run()], 100, True)
    single = closed_loop(sim, law, 100)
    want = summarize(single.error, single.effort, single.voltage, sim.dt)
    assert not gone.any() and traced is not None
    np.testing.assert_array_equal(traced[1].voltage, single.voltage)
    assert figures[1, 0] == want['tracking_rmse']
