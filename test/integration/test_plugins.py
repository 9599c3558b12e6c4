"""Plug-ins (issue 16, docs/PLUGINS.md): a controller or plant model of the user's own, named as
``package.module:Class`` or installed under the ``dz_servo.controllers`` / ``dz_servo.models``
entry points, gets its schema declared and validated as the built-ins' are, and runs in the
nodes (dz-run, lockstep), offline and in sweeps; ``dz-run compare``; the README's Python API
block runs as written.

The example package ``examples/dz_user_controller`` (installed by requirements-dev.txt) holds
the controller ``pd_precomp`` and the model ``rigid_rotor``.
"""
from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

from dz_control import api
from dz_control.config import controller_config, controller_defaults
from dz_control.controllers import CONTROLLERS, Controller, controller_class
from dz_plant.config import plant_defaults
from dz_plant.errors import ParameterError
from dz_plant.models import MODELS, model_class

ROOT = Path(__file__).resolve().parents[2]
ROTOR = ROOT / 'examples' / 'dz_user_controller' / 'rigid_rotor.yaml'
BY_CLASS = 'dz_user_controller.pd_precomp:PDPrecomp'
#: The same law kept out of the compiled loop: step per sample, the plain-Python path.
STEPWISE = 'dz_user_controller.pd_precomp:PDPrecompStepwise'
MODEL_BY_CLASS = 'dz_user_controller.rotor:RigidRotor'
_UNIT = re.compile(r'\S.*\[[^\[\]]+\]$', re.S)


@dataclass(frozen=True)
class _NoUnitGains:
    k: float = field(default=1.0, metadata={'doc': 'a gain without its unit'})


class NoUnits(Controller):
    """A plug-in whose schema does not say its units: refused."""

    name: ClassVar[str] = 'no_units'
    params_type: ClassVar[type] = _NoUnitGains

    def reset(self) -> None:
        pass

    def step(self, state: Any, ref: Any, dt: float) -> float:
        return 0.0


class NotAController:
    """Not a Controller subclass."""


def _dz_run(*args: str, timeout: float = 240.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'dz_control.tools.run', *args],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)


# -- resolution and the schema ----------------------------------------------------------------

def test_entry_points_of_the_example_package_are_found() -> None:
    assert CONTROLLERS.plugins()['pd_precomp'] == BY_CLASS
    assert MODELS.plugins()['rigid_rotor'] == MODEL_BY_CLASS
    assert controller_class('pd_precomp') is controller_class(BY_CLASS)
    assert model_class('rigid_rotor') is model_class(MODEL_BY_CLASS)
    assert controller_class('afrc').__name__ == 'AFRC'  # built-ins unchanged


@pytest.mark.parametrize('name, message', [
    ('nosuch_pkg.mod:Law', "module 'nosuch_pkg.mod' not found"),
    ('dz_control.config:NoSuchLaw', "has no class 'NoSuchLaw'"),
    (f'{__name__}:NotAController', 'is not a subclass of dz_control.controllers.base.Controller'),
    (f'{__name__}:NoUnits', 'ending with its unit in brackets'),
    ('no_such_law', 'must be one of pd_gravity, pddz, backstepping, arc, afrc, pd_precomp'),
    ('bad:name:here', 'expected package.module:Class'),
])
def test_bad_names_say_what_is_wrong(name: str, message: str) -> None:
    with pytest.raises(ParameterError, match=re.escape(message)):
        controller_config({'controller': name})


def test_a_model_plugin_must_be_a_plant_model() -> None:
    with pytest.raises(ParameterError, match='not a subclass of dz_plant.models.base.PlantModel'):
        plant_defaults(BY_CLASS)


@pytest.mark.parametrize('name', ['pd_precomp', BY_CLASS])
def test_plugin_schema_is_declared_and_validated_like_the_builtins(name: str) -> None:
    specs = controller_defaults(name)
    k_p = specs['gains.k_p']
    assert (k_p.default, k_p.min, k_p.max, k_p.read_only) == (400.0, 0.0, 1e6, False)
    assert k_p.description.endswith('[N m/rad]')
    assert all(_UNIT.match(s.description) for s in specs.values())
    with pytest.raises(ParameterError, match=r'gains.k_p must be >= 0.0'):
        controller_config({'controller': name, 'gains.k_p': -1.0})
    with pytest.raises(ParameterError, match='gains.k_p must be a number'):
        controller_config({'controller': name, 'gains.k_p': 'high'})
    with pytest.raises(ParameterError, match=r'unknown parameter\(s\): gains.k_z'):
        controller_config({'controller': name, 'gains.k_z': 1.0})
    physics = plant_defaults('rigid_rotor')['physics.inertia']
    assert physics.description.endswith('[kg m^2]') and physics.max == 100.0


def test_plugins_are_declared_ros_parameters(context: Any) -> None:
    """The nodes declare a plug-in's schema with descriptors, and refuse a live value out of
    its range as they do a built-in's."""
    from rclpy.parameter import Parameter

    from dz_control.ros.controller_node import ControllerNode
    from dz_plant.ros.plant_node import PlantNode

    ctrl = ControllerNode(parameter_overrides={'controller': BY_CLASS, 'inverse': 'none',
                                               'clock_mode': 'lockstep'}, context=context)
    plant = PlantNode(parameter_overrides={'model': 'rigid_rotor', 'clock_mode': 'lockstep'},
                      context=context)
    try:
        (d,) = ctrl.describe_parameters(['gains.b_comp'])
        assert d.description.endswith('[N m]') and not d.read_only
        assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == \
            (0.0, 1e3)
        assert not ctrl.set_parameters([Parameter('gains.k_p', value=-5.0)])[0].successful
        assert ctrl.set_parameters([Parameter('gains.k_p', value=300.0)])[0].successful
        assert ctrl.law.controller.params.k_p == 300.0
        (p,) = plant.describe_parameters(['physics.coulomb'])
        assert p.description.endswith('[N m]') and p.read_only
    finally:
        ctrl.destroy_node()
        plant.destroy_node()


# -- where it runs ----------------------------------------------------------------------------

def test_offline_by_entry_point_and_by_class_are_the_same_run() -> None:
    runs = [api.simulate(api.scenario('pmsm', controller=name, inverse='none'), 0.5)
            for name in ('pd_precomp', BY_CLASS)]
    np.testing.assert_array_equal(runs[0].voltage, runs[1].voltage)
    assert set(runs[0].signals) == {'u_pid', 'u_comp', 'integral'}
    assert api.trace_metrics(runs[0])['tracking_rmse'] < 5e-3
    # The pre-compensator is what compensates: without it the loop tracks worse.
    bare = api.simulate(api.scenario('pmsm', controller='pd_precomp', inverse='none',
                                     sets=['controller.gains.b_comp=0.0']), 0.5)
    assert api.trace_metrics(bare)['tracking_rmse'] > 2 * api.trace_metrics(runs[0])[
        'tracking_rmse']


def test_model_plugin_offline_by_entry_point_and_by_class() -> None:
    a = api.simulate(api.scenario(ROTOR), 0.25)
    b = api.simulate(api.scenario(ROTOR, sets=[f'plant.model={MODEL_BY_CLASS}']), 0.25)
    np.testing.assert_array_equal(a.true_state, b.true_state)
    assert len(a.t) == 500 and api.trace_metrics(a)['max_error'] < 5e-3


@pytest.mark.slow
@pytest.mark.parametrize('args', [
    ('pmsm', '--controller', 'pd_precomp', '--inverse', 'none'),
    ('pmsm', '--controller', BY_CLASS, '--inverse', 'none'),
    (str(ROTOR), '--set', f'plant.model={MODEL_BY_CLASS}'),
], ids=['entry-point', 'module-class', 'model-plugin'])
def test_dz_run_lockstep_runs_the_plugins(tmp_path: Path, args: tuple[str, ...]) -> None:
    out = tmp_path / 'summary.json'
    got = _dz_run(*args, '--clock-mode', 'lockstep', '--duration', '0.5', '--no-record',
                  '--json', str(out))
    assert got.returncode == 0, got.stderr[-2000:]
    summary = json.loads(out.read_text())
    assert summary['steps'] == 1000 and summary['rejected'] == 0
    assert summary['tracking_rmse'] < 5e-3
    assert summary['controller'] in ('pd_precomp', BY_CLASS)


@pytest.mark.realtime
def test_dz_run_realtime_runs_a_python_plugin(tmp_path: Path) -> None:
    """The plug-in's per-sample Python path in the realtime controller process (wall-clock
    2 kHz, its own process): it runs and tracks; held or not is the host's (exit 5 on a loaded
    machine is allowed)."""
    out = tmp_path / 'summary.json'
    got = _dz_run('pmsm', '--controller', STEPWISE, '--inverse', 'none', '--clock-mode',
                  'realtime', '--duration', '2', '--no-record', '--json', str(out))
    assert got.returncode in (0, 5), got.stderr[-2000:]
    summary = json.loads(out.read_text())
    assert summary['controller'] == STEPWISE and summary['clock_mode'] == 'realtime'
    assert summary['tracking_rmse'] < 5e-3


@pytest.mark.parametrize('name, message', [
    ('nosuch_pkg.mod:Law', 'not found'),
    ('dz_control.config:NoSuchLaw', 'has no class'),
    ('dz_control.config:ControlLaw', 'is not a subclass of'),
])
def test_dz_run_bad_plugin_names_exit_2_without_a_traceback(name: str, message: str) -> None:
    got = _dz_run('pmsm', '--controller', name, '--duration', '0.1', '--no-record', timeout=60)
    assert got.returncode == 2, got.stderr
    assert message in got.stderr and 'Traceback' not in got.stderr


@pytest.mark.parametrize('name', ['pd_precomp', BY_CLASS, STEPWISE])
def test_sweep_runs_a_plugin(tmp_path: Path, name: str) -> None:
    out = tmp_path / f'{name.replace(":", "_")}.json'
    got = _dz_run('sweep', 'pmsm', '-n', '3', '--duration', '0.25', '--controller', name,
                  '--inverse', 'none', '--json', str(out), timeout=120)
    assert got.returncode == 0, got.stderr[-2000:]
    data = json.loads(out.read_text())
    rmse = data['runs']['metrics']['tracking_rmse']
    assert len(rmse) == 3 and all(0 < v < 5e-3 for v in rmse)
    # The batch engine (compiled or run by run) gives each run's single-run figures.
    from dz_control.sweep import Distribution, sweep
    sections = api.scenario('pmsm', controller=name, inverse='none')
    again = sweep(sections, {k: Distribution('rel', -0.2, 0.2) for k in data['distributions']},
                  3, 0, duration_s=0.25)
    np.testing.assert_allclose(again.metrics['tracking_rmse'], rmse, rtol=1e-12)


# -- a plug-in's own kernel: compiled into the loops, the same figures as its step -----------

def _batch(controller: str, traces: bool = False) -> Any:
    from dz_control.batch import simulate_batch
    sections = api.scenario('pmsm', controller=controller, inverse='none')
    return simulate_batch(sections['plant'], sections['controller'], 0.25, traces=traces,
                          variations={'controller.gains.k_p': [300.0, 400.0, 500.0]})


def test_a_plugin_with_a_kernel_runs_in_the_compiled_batch_engine() -> None:
    """pd_precomp runs in the parallel batch loop (BatchResult.compiled), its stepwise twin
    run by run, and both give the same figures and traces bit for bit: the same kernel, and
    the reference, inverse and figures are kernels the NumPy code agrees with bit for bit
    (test_kernel_agreement.py)."""
    from dz_control.batch import METRIC_KEYS
    compiled, stepwise = _batch('pd_precomp', True), _batch(STEPWISE, True)
    assert compiled.compiled and not stepwise.compiled
    for key in METRIC_KEYS:
        np.testing.assert_array_equal(compiled.metrics[key], stepwise.metrics[key])
    for key in ('voltage', 'effort', 'error', 'true_state'):
        np.testing.assert_array_equal(compiled.traces[key], stepwise.traces[key])
    assert not compiled.diverged.any()
    assert np.all(compiled.metrics['tracking_rmse'] < 5e-3)
    figures = _batch('pd_precomp')           # without traces: the per-thread scratch record
    assert figures.compiled
    np.testing.assert_array_equal(figures.metrics['tracking_rmse'],
                                  compiled.metrics['tracking_rmse'])


def test_a_plugin_kernel_offline_and_per_sample_equals_its_step() -> None:
    from dz_control.config import build_control_law
    from dz_control.kernels.compiled import BUILTIN, compile_law
    from dz_user_controller.pd_precomp import PDPrecomp, pd_precomp_law
    runs = {name: api.simulate(api.scenario('pmsm', controller=name, inverse='none'), 0.5)
            for name in ('pd_precomp', STEPWISE)}
    a, b = runs.values()
    for key in ('voltage', 'effort', 'error', 'reference', 'true_state', 'torque'):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    assert set(a.signals) == set(b.signals) == {'u_pid', 'u_comp', 'integral'}
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key])
    # The node's sample (compute_values) through the compiled step, and through step.
    laws = [build_control_law({'controller': n, 'inverse': 'none'})[0]
            for n in ('pd_precomp', STEPWISE)]
    assert laws[0].compiled and laws[0].kernels is compile_law(pd_precomp_law)
    assert laws[0].kernels is not BUILTIN and not laws[1].compiled
    assert isinstance(laws[0].controller, PDPrecomp)
    for k in range(20):
        t, pos, vel = k * 5e-4, np.array([0.01 * k]), np.array([-0.2 + 0.03 * k])
        assert laws[0].compute_values(t, pos, vel, 5e-4) == laws[1].compute_values(
            t, pos, vel, 5e-4)
    assert laws[0].signals() == laws[1].signals()
    with pytest.raises(ParameterError, match='fewer than the law reads'):
        laws[0].compute_values(0.0, np.zeros(0), np.zeros(0), 5e-4)


def test_a_plugin_kernel_keeps_live_gains_and_resets() -> None:
    from dz_control.config import build_control_law
    law, _ = build_control_law({'controller': 'pd_precomp', 'inverse': 'none'})
    pos, vel = np.array([0.02]), np.array([0.0])
    law.compute_values(0.0, pos, vel, 5e-4)
    assert law.cs[0] == pytest.approx(0.02 * 5e-4) and law.controller.state is law.cs
    first = law.compute_values(5e-4, pos, vel, 5e-4)[5]      # u_pid
    law.set_gains(dataclasses.replace(law.controller.params, k_p=100.0))
    assert law.compute_values(1e-3, pos, vel, 5e-4)[5] != first
    law.reset()
    assert law.cs[0] == 0.0


# -- compare and the Python API ---------------------------------------------------------------

@pytest.mark.slow
def test_compare_tables_and_figure_builtin_and_plugins(tmp_path: Path) -> None:
    out = tmp_path / 'cmp'
    controllers = f'afrc,pd_precomp@none,{BY_CLASS}@none'
    got = _dz_run('compare', 'pmsm', '--controllers', controllers, '--duration', '0.5',
                  '--out', str(out), timeout=400)
    assert got.returncode == 0, got.stderr[-2000:]
    data = json.loads((out / 'compare.json').read_text(),
                      parse_constant=lambda c: pytest.fail(f'non-strict JSON: {c}'))
    rows = {r['label']: r for r in data['runs']}
    assert list(rows) == controllers.split(',')
    for row in rows.values():
        assert row['status'] == 'ok'
        assert set(row['main']) == {'rmse', 'max_error', 'tv_command', 'chattering'}
        assert (Path(row['bag']) / 'metadata.yaml').is_file()
    # The same law twice (entry point and module:Class) gives the same recorded figures.
    assert rows['pd_precomp@none']['main'] == rows[f'{BY_CLASS}@none']['main']
    assert rows['afrc']['main']['rmse'] < rows['pd_precomp@none']['main']['rmse']
    table = (out / 'compare.md').read_text()
    assert all(f'| {label} |' in table for label in rows)
    assert (out / 'compare.png').stat().st_size > 10_000
    again = _dz_run('compare', 'pmsm', '--controllers', 'afrc', '--duration', '0.2',
                    '--out', str(out), timeout=60)
    assert again.returncode == 2 and '--force' in again.stderr
    forced = _dz_run('compare', 'pmsm', '--controllers', 'afrc', '--duration', '0.2',
                     '--out', str(out), '--force', timeout=200)
    assert forced.returncode == 0, forced.stderr[-2000:]
    assert [r['label'] for r in json.loads((out / 'compare.json').read_text())['runs']] == \
        ['afrc']


def test_compare_checks_every_controller_before_running(tmp_path: Path) -> None:
    got = _dz_run('compare', 'pmsm', '--controllers', 'afrc,nosuch_pkg.mod:Law',
                  '--out', str(tmp_path / 'c'), timeout=60)
    assert got.returncode == 2 and 'not found' in got.stderr and 'Traceback' not in got.stderr
    assert not (tmp_path / 'c').exists()


def test_readme_python_api_block_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    text = (ROOT / 'README.md').read_text()
    section = text[text.index('## Python API'):]
    block = re.search(r'```python\n(.*?)```', section, re.S).group(1)
    assert 'duration_s=2.0' in block
    monkeypatch.setenv('TMPDIR', str(tmp_path))
    import tempfile
    monkeypatch.setattr(tempfile, 'tempdir', str(tmp_path))
    exec(compile(block.replace('duration_s=2.0', 'duration_s=0.2'), 'README.md', 'exec'), {})
    out = capsys.readouterr().out
    assert 'tracking RMSE' in out and "'signal.z'" in out
    pngs = sorted(p.name for p in tmp_path.rglob('*.png'))
    assert pngs == ['offline_estimates.png', 'offline_tracking.png']
