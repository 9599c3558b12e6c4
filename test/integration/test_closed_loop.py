"""Issue 3 acceptance: real plant and controller nodes in one executor, lockstep, through DDS."""
from __future__ import annotations

import numpy as np
import pytest

from dz_control.ros.compose import run_scenario
from dz_control.scenario import select_controller
from dz_control.scenario import load_scenario


def _run(scenario: str, duration: float, controller: str | None = None,
         inverse: str | None = None):
    sections = load_scenario(scenario)
    sections['plant']['clock_mode'] = 'lockstep'
    sections['plant']['duration_s'] = duration
    sections['run']['duration_s'] = duration
    if controller is not None:
        select_controller(sections['controller'], controller)
    if inverse is not None:
        sections['controller']['inverse'] = inverse
    return run_scenario(scenario, sections, stall_timeout_s=20.0)


def test_pmsm_c4_tracks_reference_in_lockstep():
    result = _run('pmsm', 2.0, controller='afrc', inverse='smooth')
    s = result.summary
    assert result.steps == 4000 and s['samples'] == 4000
    assert s['rejected'] == 0 and s['late'] == 0
    assert s['tracking_rmse'] < 2e-4, s


@pytest.mark.slow
@pytest.mark.parametrize('scenario', ['delay_example_1', 'delay_example_2'])
def test_delay_examples_bounded_and_converge(scenario):
    result = _run(scenario, 10.0)
    assert np.all(np.isfinite(result.samples['error']))
    s = result.summary
    assert s['max_error'] < 10.0, s
    assert s['final_error'] < 0.05, s


@pytest.mark.slow
@pytest.mark.parametrize('scenario', ['cart_pendulum', 'furuta'])
@pytest.mark.parametrize('controller,inverse', [('pddz', 'nonsmooth'), ('pd_gravity', 'none')])
def test_pendulums_stabilized(scenario, controller, inverse):
    result = _run(scenario, 10.0, controller=controller, inverse=inverse)
    s = result.summary
    # The pendulum angle stays near upright for the whole run and ends close to the set point.
    assert s['max_error'] < 0.3, s
    assert s['final_error'] < 0.05, s


def test_dz_run_main_writes_summary_json_and_bag(tmp_path):
    import json

    from dz_control.analysis import compute_metrics, load_run
    from dz_control.ros.compose import SUMMARY_KEYS
    from dz_control.tools.run import main
    out = tmp_path / 'run'
    assert main(['pmsm', '--duration', '0.5', '--out', str(out), '--json',
                 str(tmp_path / 's.json')]) == 0
    summary = json.loads((tmp_path / 's.json').read_text())
    assert set(SUMMARY_KEYS) <= set(summary)
    assert (out / 'metadata.yaml').is_file() and (out / 'summary.json').is_file()
    assert summary['recorded']['/joint_states'] == 1001 and summary['recording_loss'] == 0
    # The bag, read independently, gives the same tracking RMSE as the live summary.
    metrics = compute_metrics(load_run(out))
    assert metrics.tracking_rmse == pytest.approx(summary['tracking_rmse'], rel=1e-9)


@pytest.mark.parametrize('argv,code', [
    (['pmsm', '--set', 'controller.gains.k_z=-1', '--no-record'], 2),
    (['pmsm', '--set', 'plant.deadzone.m_p=0', '--no-record'], 2),
    (['no_such_scenario', '--no-record'], 2),
    (['pmsm', '--controller', 'lqr', '--no-record'], 2),
])
def test_dz_run_bad_parameters_exit_2(argv, code, capsys):
    from dz_control.tools.run import main
    assert main(argv) == code
    assert 'invalid parameter' in capsys.readouterr().err


@pytest.mark.slow
def test_dz_run_identify_then_run(tmp_path):
    import json

    from dz_control.tools.run import main
    assert main(['pmsm', '--identify', '--duration', '0.5', '--out', str(tmp_path / 'r'),
                 '--json', str(tmp_path / 's.json')]) == 0
    s = json.loads((tmp_path / 's.json').read_text())
    ident = s['identification']
    for key, true in (('m_p', 36.65), ('b_p', 0.082), ('m_n', 38.54), ('b_n', -0.063)):
        assert ident['fit'][key] == pytest.approx(true, rel=0.01, abs=0.003)
    assert ident['configured']['tracking_rmse'] < 2e-4 and s['tracking_rmse'] < 2e-4
    assert (tmp_path / 'r' / 'identified_deadzone.yaml').is_file()


@pytest.mark.parametrize('scenario', ['pmsm', 'cart_pendulum'])
def test_ros_lockstep_matches_offline_loop(scenario):
    """Through the real nodes and DDS, lockstep gives the offline closed loop's trajectory (the
    controller takes t and dt from stamps in ns, hence ~1e-13 rather than bit equality)."""
    from dz_control.simulate import simulate
    sections = load_scenario(scenario)
    trace = simulate(sections['plant'], sections['controller'], 1.0)
    result = _run(scenario, 1.0)
    np.testing.assert_allclose(result.samples['error'], trace.error, rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.samples['voltage'], trace.voltage, rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.samples['effort_desired'], trace.effort, rtol=0, atol=1e-9)


def test_a_finished_run_leaves_no_ros_context_behind(tmp_path):
    """release_context: a run's context (and with it its DDS participant, whose readers got
    every message of the next run: a realtime run after a lockstep one in one process faulted
    with on-time 0.911) is gone when run_scenario returns. Counted as Context objects the run
    created, not as threads: the suite's other tests start and end threads of their own."""
    import gc

    from rclpy.context import Context

    def contexts() -> set[int]:
        # type(), not isinstance(): some objects (numpy's BagObj) raise on __class__.
        return {id(o) for o in gc.get_objects() if type(o) is Context}

    before = contexts()
    for i, record in enumerate((False, True)):
        sections = load_scenario('pmsm')
        sections['plant'].update(clock_mode='lockstep', duration_s=0.2)
        sections['run']['duration_s'] = 0.2
        run_scenario('pmsm', sections, record=record, out_dir=tmp_path / f'run{i}')
        assert contexts() <= before, 'a run left its ROS context alive'
