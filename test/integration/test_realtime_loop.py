"""Realtime that closes the loop, or says so: streaming from the start, fresh commands only,
fault instead of divergence, and a summary whose counters agree with the bag.

The wall clock is judged loosely here (the suite shares a 2-core host): a realtime run may end
0 (held) or 5 (not held), and the test checks that the verdict, the exit code, the summary and
the bag agree. The figures themselves are dz-bench's (``dz-bench --only realtime``).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from dz_control.bag import BagReader, header_stamp_ns
from dz_control.realtime import REALTIME_KEYS
from dz_plant.errors import EXIT_FAULT, EXIT_NOT_HELD, EXIT_OK
from dz_plant.ros.qos import REALTIME_QOS, STATE_QOS, ns_to_stamp

from .conftest import realtime_host_or_skip, spin_until, stop_with_sigint

ROOT = Path(__file__).resolve().parents[2]


def _strict(text: str):
    def refuse(name: str) -> None:
        raise ValueError(f'non-strict JSON constant {name}')
    return json.loads(text, parse_constant=refuse)


def _dz_run(*args: str, timeout: float = 180.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'dz_control.tools.run', *args],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)))


def _plant(*params: str) -> subprocess.Popen:
    args = [sys.executable, '-m', 'dz_plant.ros.plant_node', '--ros-args']
    for p in ('clock_mode:=realtime', *params):
        args += ['-p', p]
    return subprocess.Popen(args, env=dict(os.environ, PYTHONPATH=str(ROOT)),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _stop(proc: subprocess.Popen) -> tuple[int, str]:
    return stop_with_sigint(proc)


class _Probe:
    """Counts joint states and keeps the plant's diagnostics; optionally answers each state
    with the stamp of the state ``lag`` samples older (a stale commander)."""

    def __init__(self, context, lag: int | None = None) -> None:
        self.node = Node('rt_probe', context=context)
        self.states: list[JointState] = []
        self.diag: list[tuple[int, dict[str, str]]] = []
        self.lag = lag
        self.pub = self.node.create_publisher(JointState, 'drive/command', STATE_QOS)
        self.node.create_subscription(JointState, 'joint_states', self._on_state, REALTIME_QOS)
        self.node.create_subscription(DiagnosticArray, 'diagnostics', self._on_diag, 50)

    def _on_state(self, msg: JointState) -> None:
        self.states.append(msg)
        if self.lag is not None:
            ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec - self.lag * 500_000
            if ns >= 0:
                cmd = JointState(name=['motor'], effort=[0.5])
                ns_to_stamp(ns, cmd.header.stamp)
                self.pub.publish(cmd)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.endswith('servo drive'):
                self.diag.append((st.level, {kv.key: kv.value for kv in st.values}))


@pytest.mark.realtime
def test_lone_plant_streams_from_the_start_torque_off(context):
    """As a drive does: states from the start with no commander, torque off (ERROR), and the
    torque sensor sees only its noise."""
    proc = _plant()
    probe = _Probe(context)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(probe.node)
    try:
        assert spin_until(ex, lambda: len(probe.states) > 1000 and probe.diag, 30.0), (
            len(probe.states), probe.diag[-1:])
    finally:
        code, err = _stop(proc)
        probe.node.destroy_node()
    level, values = probe.diag[-1]
    assert values['watchdog'] == 'torque_off'
    assert level == DiagnosticStatus.ERROR
    assert 'nan' not in values.values()
    assert abs(np.mean([s.effort[0] for s in probe.states[-200:]])) < 0.05
    stamps = np.array([s.header.stamp.sec * 10**9 + s.header.stamp.nanosec
                       for s in probe.states])
    assert np.all(stamps % 500_000 == 0) and np.all(np.diff(stamps) > 0)
    assert code == 130 and 'Traceback' not in err, err  # stopped by SIGINT (streaming)


@pytest.mark.realtime
def test_stale_commands_are_counted_never_applied_and_do_not_feed_the_watchdog(context):
    """Every answer is 10 samples old (max_command_age 4): all stale, torque stays off, and
    no tick counts as on time."""
    proc = _plant('max_command_age:=4')
    probe = _Probe(context, lag=10)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(probe.node)
    try:
        assert spin_until(ex, lambda: probe.diag and int(probe.diag[-1][1].get(
            'stale_commands', 0)) > 200, 30.0), probe.diag[-1:]
    finally:
        _stop(proc)
        probe.node.destroy_node()
    _, values = probe.diag[-1]
    assert values['watchdog'] == 'torque_off'
    assert int(values['torque_off_events']) == 0   # never on, so never went off
    assert int(values['missed_commands']) == int(values['ticks'])
    assert float(values['on_time_ratio']) == 0.0
    assert abs(np.mean([s.effort[0] for s in probe.states[-200:]])) < 0.05  # DZ(0.5 V) = 15 N m


@pytest.mark.realtime
def test_realtime_run_summary_agrees_with_exit_code_and_bag(tmp_path):
    # The run must start: on a host whose CPU the loop saturates, plant/reset went unanswered
    # (the plant's executor starved below the loop's FIFO threads) and dz-run exited 1.
    realtime_host_or_skip()
    out = tmp_path / 'run'
    res = _dz_run('pmsm', '--clock-mode', 'realtime', '--duration', '3', '--out', str(out))
    assert res.returncode in (EXIT_OK, EXIT_NOT_HELD), res.stdout + res.stderr
    assert 'Traceback' not in res.stderr
    summary = _strict((out / 'summary.json').read_text())
    rt = summary['realtime']
    assert set(REALTIME_KEYS) <= set(rt)
    assert rt['held'] == (res.returncode == EXIT_OK), (rt, res.returncode)
    lines = res.stdout.splitlines()
    assert lines[0].startswith('REALTIME HELD' if rt['held'] else 'REALTIME NOT HELD'), lines[:3]
    for key in ('missed', 'stale', 'rejected', 'skipped_states', 'torque_off_events'):
        assert isinstance(rt[key], int) and rt[key] >= 0, (key, rt[key])
    assert summary['steps'] == 6000 and rt['ticks'] == 6000
    # Every sample is in the metrics but those of states the newest-only controller never
    # computed on (skipped, counted): a fresh clone's CI run had 5,999 of 6,000.
    assert abs(summary['samples'] + rt['skipped_states'] - 6000) <= 1, (
        summary['metrics_over'], rt['skipped_states'])
    if summary['samples'] < 6000:
        assert f"{summary['samples']} of 6000" in summary['metrics_over']
    assert 0.0 <= rt['on_time_ratio'] <= 1.0
    # Wall time is the run's own (6,000 ticks at about 2 kHz), not start-up and drain.
    assert 2.5 < summary['wall_s'] < 4.5, summary['wall_s']
    assert set(rt['cpu_percent']) == {'plant', 'controller', 'run'}
    # Each measured, the plant's too when it ended before dz-run's last look (it was null).
    assert all(isinstance(v, float) for v in rt['cpu_percent'].values()), rt['cpu_percent']
    # The bag starts at sample 0 (the reset) and holds states 0..N and every answer, but the
    # periods the plant stepped unpublished after a stall over 20 ms (overruns).
    reader = BagReader(out)
    states = [header_stamp_ns(m.data) for m in reader.messages(['/joint_states'])]
    assert states[0] == 0 and len(states) == 6001 - rt['overruns'], rt
    gaps = np.diff(states)
    assert np.all(gaps % 500_000 == 0) and np.all(gaps > 0)
    assert int(np.sum(gaps // 500_000 - 1)) == rt['overruns'], rt
    commands = sum(1 for _ in reader.messages(['/drive/command']))
    assert abs(commands + rt['skipped_states'] - 6001) <= 1, (commands, rt['skipped_states'])
    # Never diverged: a loop that cannot keep up faults (exit 4) instead.
    assert summary['tracking_rmse'] < 1e-3, summary['tracking_rmse']


def test_following_error_limit_faults_instead_of_diverging(tmp_path):
    """Lockstep (deterministic): a limit below the loop's error trips after the capture; the
    drive goes torque off, the run ends with exit 4, and summary and bag are written."""
    out = tmp_path / 'run'
    # A limit this tight is never captured (the band is a tenth of it, 3e-6; the loop's error
    # is 1.6e-5 in its first 200 samples): capture_timeout_s trips it.
    res = _dz_run('pmsm', '--clock-mode', 'lockstep', '--duration', '2', '--out', str(out),
                  '--set', 'controller.following_error_limit=3e-5',
                  '--set', 'controller.capture_timeout_s=0.5')
    assert res.returncode == EXIT_FAULT, res.stdout + res.stderr
    assert 'dz-run: drive fault: ' in res.stderr and 'Traceback' not in res.stderr
    assert res.stdout.splitlines()[0].startswith('DRIVE FAULT: following error')
    summary = _strict((out / 'summary.json').read_text())
    assert 'following error' in summary['fault']
    assert summary['steps'] < 4000    # the run ended at the fault, not at 2 s
    assert (out / 'metadata.yaml').is_file()
    assert summary['max_error'] < 1e-3  # tripped at the limit's scale, did not diverge


@pytest.mark.realtime
def test_realtime_fault_ends_the_run_with_its_code(tmp_path):
    res = _dz_run('pmsm', '--clock-mode', 'realtime', '--duration', '3', '--no-record',
                  '--set', 'controller.following_error_limit=3e-5')
    assert res.returncode == EXIT_FAULT, res.stdout + res.stderr
    assert 'drive fault' in res.stderr and 'Traceback' not in res.stderr


@pytest.mark.parametrize('bad', ['no_positions', 'nan', 'inf_velocity'])
def test_controller_rejects_malformed_and_non_finite_states_and_keeps_running(context, bad):
    """A joint state with no positions, or a NaN/Inf in it, is rejected and counted; the
    controller keeps answering the good states after it (it died with an IndexError before)."""
    from dz_control.ros.controller_node import ControllerNode
    from dz_control.scenario import load_scenario
    ctrl = ControllerNode(parameter_overrides=dict(load_scenario('pmsm')['controller'],
                                                   clock_mode='lockstep'), context=context)
    node = Node('bad_plant', context=context)
    pub = node.create_publisher(JointState, 'joint_states', STATE_QOS)
    answers: list[float] = []
    node.create_subscription(JointState, 'drive/command',
                             lambda m: answers.append(m.effort[0]), STATE_QOS)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(ctrl)
    ex.add_node(node)

    def state(k: int, position: list[float], velocity: list[float]) -> JointState:
        msg = JointState(name=['motor'], position=position, velocity=velocity, effort=[0.0])
        ns_to_stamp(k * 500_000, msg.header.stamp)
        return msg

    try:
        assert spin_until(ex, lambda: pub.get_subscription_count() > 0, 10.0)
        pub.publish(state(0, [0.0], [0.0]))
        assert spin_until(ex, lambda: len(answers) == 1, 10.0)
        malformed = {'no_positions': state(1, [], []), 'nan': state(1, [float('nan')], [0.0]),
                     'inf_velocity': state(1, [0.0], [float('inf')])}[bad]
        pub.publish(malformed)
        assert spin_until(ex, lambda: ctrl.rejected_states == 1, 10.0)
        pub.publish(state(2, [1e-5], [0.0]))
        assert spin_until(ex, lambda: len(answers) == 2, 10.0), 'the controller stopped'
        assert all(np.isfinite(answers))
    finally:
        ctrl.destroy_node()
        node.destroy_node()


def test_a_stall_is_stepped_on_not_caught_up(context):
    """After a stall (over 20 ms) the plant steps over the periods that passed with the
    drive's rule (the motor does not wait) and publishes nothing for them; they are overruns
    and missed periods, and the grid rate keeps them. The physics equals the same steps taken
    one by one, and the run's last sample is never passed."""
    from dz_plant.ros.plant_node import PlantNode
    params = {'clock_mode': 'realtime', 'duration_s': 0.005}  # 10 samples
    plant = PlantNode(parameter_overrides=params, context=context)
    twin = PlantNode('twin', parameter_overrides=params, context=context)
    try:
        for node in (plant, twin):
            node._voltage = 0.3
            node.gate.newest_step = 0   # the answer to state 0 is in
        assert plant._step_unpublished(5, enabled=True) == 5
        # The rule per period: fresh for max_command_age (4) states after the answer, then 0 V.
        for _ in range(5):
            fresh = twin.gate.fresh(twin.sim.step_index, twin.max_command_age)
            twin.sim.step(0.3 if fresh else 0.0, enabled=True)
        assert plant.sim.step_index == 5
        assert np.array_equal(plant.sim.state, twin.sim.state)
        assert (plant.overruns, plant.missed_commands, plant._stats.ticks) == (5, 5, 5)
        # Near the end: capped so that the run's last sample is still a published tick.
        assert plant._step_unpublished(100, enabled=True) == 4
        assert plant.sim.step_index == 9 and plant.overruns == 9
    finally:
        plant.destroy_node()
        twin.destroy_node()
