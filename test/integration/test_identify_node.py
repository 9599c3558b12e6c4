"""Identification node + plant node in real executors (issue 4 acceptance).

The plant (PMSM, torque noise 0.02 N m) is configured with a dead-zone; the identification node
locks the rotor, sweeps, releases it and must recover that dead-zone: slopes within 1 %,
breakpoints within 3 mV. Both clock modes, two clearly different dead-zones, the bag path, and
the failure paths (nothing written).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from dz_control.identification import PARAMETER_NAMES
from dz_control.ros.identify_node import IdentifyNode, main, offline_parameters
from dz_control.ros.record_node import Recorder
from dz_control.scenario import load_scenario
from dz_plant.errors import ParameterError
from dz_plant.ros.plant_node import PlantNode
from dz_plant.rt import LOOP_SWITCH_INTERVAL_S

from .conftest import realtime_host_or_skip, spin_until

PAPER = {'deadzone.m_p': 36.65, 'deadzone.b_p': 0.082, 'deadzone.m_n': 38.54,
         'deadzone.b_n': -0.063}
OTHER = {'deadzone.m_p': 12.0, 'deadzone.b_p': 0.35, 'deadzone.m_n': 20.0,
         'deadzone.b_n': -0.5}
# A short sweep for the default run (the full config/pmsm.yaml sweep is the slow test below).
SHORT = {'sweep.settle_s': 0.005, 'sweep.hold_s': 0.02, 'sweep.repeats': 1,
         'sweep.zero_s': 0.01}
# OTHER's band is 0.85 V wide: sweep +-1 V with 128 DAC LSB (exact codes) per step.
WIDE = {**SHORT, 'sweep.v_min': -1.0, 'sweep.v_max': 1.0, 'sweep.step_v': 0.0390625}


@pytest.fixture
def nodes(context):
    """Nodes to destroy before the context shuts down (the realtime plant runs a thread)."""
    made: list = []
    yield made
    for node in reversed(made):
        node.destroy_node()


def _plant(context, deadzone, clock_mode='lockstep', **extra):
    return PlantNode(parameter_overrides={'model': 'pmsm', 'clock_mode': clock_mode,
                                          'sensors.torque_noise_std': 0.02, **deadzone, **extra},
                     context=context)


def _run(context, nodes, plant, params, timeout_s=120.0):
    nodes.append(plant)
    node = IdentifyNode(parameter_overrides=params, context=context)
    nodes.append(node)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(plant)
    ex.add_node(node)
    assert spin_until(ex, node.finished.done, timeout_s), 'identification did not finish'
    spin_until(ex, lambda: False, 0.05)   # let the release and last messages settle
    return node, ex


def _check_recovered(fit, deadzone):
    truth = [deadzone[f'deadzone.{n}'] for n in PARAMETER_NAMES]
    est = fit.values
    for i in (0, 2):   # slopes within 1 %
        assert abs(est[i] - truth[i]) <= 0.01 * truth[i], (PARAMETER_NAMES[i], est[i], truth[i])
    for i in (1, 3):   # breakpoints within 3 mV
        assert abs(est[i] - truth[i]) <= 3e-3, (PARAMETER_NAMES[i], est[i], truth[i])
    return truth


def _check_file(path: Path, fit):
    params = load_scenario(path)['controller']
    assert params == {f'deadzone.{n}': v for n, v in zip(PARAMETER_NAMES, fit.values)}


@pytest.mark.parametrize('deadzone, sweep', [(PAPER, SHORT), (OTHER, WIDE)],
                         ids=['paper', 'other'])
def test_lockstep_recovers_configured_deadzone(context, nodes, tmp_path, deadzone, sweep):
    plant = _plant(context, deadzone)
    out = tmp_path / 'identified.yaml'
    node, _ = _run(context, nodes, plant, {**sweep, 'output': str(out)})
    assert node.finished.result() is True, node.error
    fit = node.fit
    truth = _check_recovered(fit, deadzone)
    # The sweep is designed from unrounded DAC codes, so the intervals are honest here too.
    assert all(fit.contains(*truth, simultaneous=True)), fit.summary_lines()
    assert fit.noise_std == pytest.approx(0.02, rel=0.15)
    _check_file(out, fit)
    # Lockstep: every state answered exactly once, nothing rejected or stale, rotor released.
    assert plant.counters()['stale'] == 0 and plant.counters()['rejected'] == 0
    stamps = node.record.command_t
    assert np.all(np.diff(stamps) > 0)
    np.testing.assert_allclose(np.diff(stamps), 5e-4, atol=1e-12)
    assert len(stamps) == plant.sim.step_index   # the plant stepped once per answer
    assert plant.sim.locked is False
    assert node.sweep_sim_s >= node.schedule.duration_s


@pytest.mark.realtime
def test_realtime_recovers_paper_deadzone(context, nodes, tmp_path):
    # Its subject needs the loop to answer in time: the identify node answers from this
    # process's executor, and when it falls more than max_command_age behind, the drive applies
    # 0 V (its safety rule) in the middle of a step. On a host whose bare round trip is over
    # 150 us at p50 (10M-iteration loop 1.0-1.2 s), answers came 4.5-21 ms apart at the median
    # and up to 60-290 ms late, and 3 of 3 sweeps were refused (2026-12-17, 07:40 UTC).
    realtime_host_or_skip()
    # The identification node answers from this process (GIL shared with the tick): allow its
    # late answers as fresh for the 20 ms settle (a step holds one voltage, so a late answer
    # costs nothing); with the default 2 ms they were stale, 0 V, and 38 of 121 points outliers.
    plant = _plant(context, PAPER, clock_mode='realtime', max_command_age=40)
    out = tmp_path / 'identified.yaml'
    # A realtime loop answers a few samples late (more under load): the default 20 ms settle.
    sweep = {**SHORT, 'sweep.settle_s': 0.02}
    before = sys.getswitchinterval()
    node, _ = _run(context, nodes, plant, {**sweep, 'output': str(out)}, timeout_s=60.0)
    # The tick thread shares this process's GIL: the plant asks for a 20 us hand-off while it
    # runs (with the default 5 ms, 2 of 3 sweeps here were refused, dz_plant/rt.py) and gives
    # the interval back when it is destroyed.
    assert sys.getswitchinterval() == pytest.approx(LOOP_SWITCH_INTERVAL_S)
    assert node.finished.result() is True, node.error
    _check_recovered(node.fit, PAPER)
    _check_file(out, node.fit)
    assert plant.sim.locked is False
    nodes.remove(plant)
    plant.destroy_node()
    assert sys.getswitchinterval() == pytest.approx(before)


@pytest.mark.slow
def test_default_pmsm_sweep(context, nodes, tmp_path, capsys):
    """The shipped config/pmsm.yaml plant + identify sections, unchanged but for lockstep."""
    scenario = load_scenario('pmsm')
    plant = PlantNode(parameter_overrides={**scenario['plant'], 'clock_mode': 'lockstep'},
                      context=context)
    out = tmp_path / 'pmsm_identified.yaml'
    node, _ = _run(context, nodes, plant, {**scenario['identify'], 'output': str(out)},
                   timeout_s=180.0)
    assert node.finished.result() is True, node.error
    truth = _check_recovered(node.fit, PAPER)
    assert all(node.fit.contains(*truth, simultaneous=True)), node.fit.summary_lines()
    np.testing.assert_allclose(node.schedule.duration_s, 17.18, atol=1e-9)
    with capsys.disabled():
        print(f'\n[identify, config/pmsm.yaml] sweep {node.schedule.duration_s:.2f} s sim time')
        for line in node.fit.summary_lines():
            print(f'[identify]   {line}')


def test_from_bag_matches_live_fit(context, tmp_path, monkeypatch, capsys):
    """Record a live sweep with the project's recorder, fit it offline with dz-identify.

    The offline fit neither initialises rclpy nor creates a node.
    """
    recorder = Recorder(parameter_overrides={
        'topics': ['joint_states', 'drive/command'], 'output_dir': str(tmp_path),
        'bag_name': 'sweep', 'periodic_topics': ['joint_states']}, context=context)
    plant = _plant(context, PAPER)
    node = IdentifyNode(parameter_overrides=SHORT, context=context)
    ex = SingleThreadedExecutor(context=context)
    for n in (recorder, plant, node):
        ex.add_node(n)
    assert spin_until(ex, node.finished.done, 120.0)
    assert node.finished.result() is True, node.error
    spin_until(ex, lambda: False, 0.3)   # the recorder drains its queues
    recorder.close()
    for n in (recorder, plant, node):
        n.destroy_node()
    out = tmp_path / 'from_bag.yaml'
    ros = ['--ros-args'] + [a for k, v in SHORT.items() for a in ('-p', f'{k}:={v}')]

    def no_ros(*args, **kwargs):
        raise AssertionError('dz-identify --from-bag must not start ROS')

    monkeypatch.setattr(rclpy, 'init', no_ros)
    monkeypatch.setattr(IdentifyNode, '__init__', no_ros)
    capsys.readouterr()
    assert main(['dz-identify', '--from-bag', str(tmp_path / 'sweep'), '--output', str(out),
                 *ros]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith('bag: ') and f'wrote {out}' in printed
    offline = load_scenario(out)['controller']
    for name, live in zip(PARAMETER_NAMES, node.fit.values):
        # Same samples but the final state, which the bag holds and the live node never saw.
        assert offline[f'deadzone.{name}'] == pytest.approx(live, rel=1e-4, abs=1e-6)
    assert 'bag:' in out.read_text()


def test_fit_failure_writes_nothing_and_releases(context, nodes, tmp_path):
    # b_p = 0.35 V is beyond the +-0.3 V sweep: the positive breakpoint is never crossed.
    plant = _plant(context, {**PAPER, 'deadzone.b_p': 0.35})
    out = tmp_path / 'identified.yaml'
    node, _ = _run(context, nodes, plant, {**SHORT, 'output': str(out)})
    assert node.finished.result() is False
    assert 'does not cross the positive breakpoint' in node.error and 'sweep.v_max' in node.error
    assert not out.exists()
    assert plant.sim.locked is False


def test_no_plant_times_out(context, nodes, tmp_path):
    out = tmp_path / 'x.yaml'
    node = IdentifyNode(parameter_overrides={'service_timeout_s': 0.3, 'output': str(out)},
                        context=context)
    nodes.append(node)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    assert spin_until(ex, node.finished.done, 10.0)
    assert node.finished.result() is False
    assert 'plant/lock_rotor' in node.error and 'service_timeout_s' in node.error
    assert not out.exists()


@pytest.mark.parametrize('params, name', [
    ({'sweep.step_v': -0.01}, 'sweep.step_v'),
    ({'sweep.v_max': -0.2}, 'sweep.v_max'),
    ({'sweep.repeats': 0}, 'sweep.repeats'),
    ({'sweep.settle_s': 'long'}, 'sweep.settle_s'),
    ({'sweep.bogus': 1.0}, 'sweep.bogus'),
])
def test_bad_parameters_name_the_parameter(context, params, name):
    with pytest.raises(ParameterError, match=name.replace('.', r'\.')):
        IdentifyNode(parameter_overrides=params, context=context)


def test_parameters_have_descriptors(context):
    node = IdentifyNode(parameter_overrides={}, offline=True, context=context)
    try:
        d = node.describe_parameter('sweep.v_max')
        assert 'V' in d.description and d.floating_point_range
        assert node.get_parameter('sweep.step_v').value == pytest.approx(10 / 1024)
        # Read once at start: live changes are refused, not silently ignored.
        from rclpy.parameter import Parameter
        result = node.set_parameters([Parameter('sweep.v_max', value=0.5)])[0]
        assert not result.successful
    finally:
        node.destroy_node()


def test_offline_parameters_match_rclpy(tmp_path):
    """--from-bag reads the ROS arguments itself: same values as rclpy gives the node."""
    first = tmp_path / 'first.yaml'
    first.write_text(yaml.safe_dump({
        '/**': {'ros__parameters': {'sweep': {'v_max': 0.4, 'hold_s': 0.03}, 'joint': 'all',
                                     'use_sim_time': True}},
        'identify': {'ros__parameters': {'sweep': {'v_max': 0.5}, 'output': 'a.yaml'}},
        '/*': {'ros__parameters': {'confidence': 0.9}},
        '/**/identify': {'ros__parameters': {'sweep.repeats': 3}},
        '/rig/*': {'ros__parameters': {'controller_node': 'rig_controller'}},
        'plant': {'ros__parameters': {'model': 'pmsm'}}}))
    second = tmp_path / 'second.yaml'
    second.write_text(yaml.safe_dump({'identify': {'ros__parameters': {'sweep.v_max': 0.6}},
                                      '/**': {'ros__parameters': {'joint': 'motor'}}}))
    config = Path(__file__).resolve().parents[2] / 'config' / 'pmsm.yaml'
    cases = [
        ['--params-file', str(config), '-p', 'sweep.settle_s:=1e-3', '-p', 'output:=x.yaml'],
        ['-p', 'sweep.v_min:=-1', '--params-file', str(first), '-p', 'identify:joint:=j',
         '--params-file', str(second), '-p', 'sweep.hold_s:=0.5'],
        ['-r', '__ns:=/rig', '--params-file', str(first), '--', '--from-bag', 'b', '--ros-args',
         '-p', 'sweep.zero_s:=0'],
        ['-r', '__node:=other', '--log-level', 'warn', '--params-file', str(first), '-p',
         'other:output:=o.yaml', '-p', 'identify:output:=i.yaml'],
    ]
    for case in cases:
        argv = ['dz-identify', '--ros-args', *case]
        ctx = Context()
        rclpy.init(args=argv, context=ctx)
        try:
            node = Node('identify', context=ctx)
            expected = {k: p.value for k, p in node._parameter_overrides.items()
                        if k != 'use_sim_time'}
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=ctx)
        assert offline_parameters(argv) == expected, case


def test_main_exit_codes(tmp_path):
    assert main(['dz-identify', '--ros-args', '-p', 'sweep.repeats:=0']) == 2
    assert main(['dz-identify', '--bogus']) == 2
    # Malformed ROS arguments are an invalid argument, on both paths.
    assert main(['dz-identify', '--from-bag', str(tmp_path / 'none'), '--ros-args', '-p',
                 'sweep.repeats']) == 2
    assert main(['dz-identify', '--from-bag', str(tmp_path / 'none'), '--ros-args', '-p',
                 'sweep.repeats:=0']) == 2
    out = tmp_path / 'x.yaml'
    # A missing input bag is an invalid input file (exit 2, as README documents).
    assert main(['dz-identify', '--from-bag', str(tmp_path / 'none'), '-o', str(out)]) == 2
    assert not out.exists()
    # --params-file with the shipped scenario is accepted (identify section).
    config = Path(__file__).resolve().parents[2] / 'config' / 'pmsm.yaml'
    assert main(['dz-identify', '--from-bag', str(tmp_path / 'none'), '--ros-args',
                 '--params-file', str(config)]) == 2
    assert math.isfinite(yaml.safe_load(config.read_text())['/**/identify']['ros__parameters'][
        'sweep.v_max'])
