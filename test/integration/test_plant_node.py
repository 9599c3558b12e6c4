"""The plant node in real executors: rate, lockstep determinism, bad parameters and commands."""
from __future__ import annotations

import hashlib
import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool

from dz_control.ros.spinner import DirectSpinner, hot_subscriptions
from dz_plant.errors import ParameterError
from dz_plant.ros.plant_node import PlantNode
from dz_plant.ros.qos import REALTIME_QOS, STATE_QOS

from .conftest import spin_until, stop_with_sigint

ROOT = Path(__file__).resolve().parents[2]


class Responder:
    """A test commander: answers every state with a voltage ``volts(stamp_ns)``."""

    def __init__(self, context, volts=lambda ns: 0.2, name='motor', answer=True,
                 qos=STATE_QOS) -> None:
        self.node = Node('responder', context=context)
        self.pub = self.node.create_publisher(JointState, 'drive/command', STATE_QOS)
        self.states: list[JointState] = []
        self.arrivals: list[int] = []
        self.volts = volts
        self.name = name
        self.answer = answer
        self.node.create_subscription(JointState, 'joint_states', self._cb, qos)

    def _cb(self, msg: JointState) -> None:
        self.arrivals.append(time.monotonic_ns())
        self.states.append(msg)
        if self.answer:
            self.send(msg.header.stamp, self.volts(msg.header.stamp.sec * 10**9
                                                   + msg.header.stamp.nanosec))

    def send(self, stamp, volts, name=None) -> None:
        cmd = JointState()
        cmd.header.stamp = stamp
        cmd.name = [self.name if name is None else name]
        cmd.effort = [float(v) for v in np.atleast_1d(volts)]
        self.pub.publish(cmd)


def _run_lockstep(context, duration_s: float, **params):
    plant = PlantNode(parameter_overrides={'clock_mode': 'lockstep', 'duration_s': duration_s,
                                           **params}, context=context)
    responder = Responder(context, volts=lambda ns: 0.3 * np.sin(2 * np.pi * ns * 1e-9) + 0.1)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(plant)
    ex.add_node(responder.node)
    assert spin_until(ex, plant.finished.done, 60.0), 'lockstep run did not finish'
    spin_until(ex, lambda: False, 0.1)
    result = (plant.sim.step_index, plant.sim.state, list(responder.states), plant.counters())
    plant.destroy_node()
    responder.node.destroy_node()
    return result


def _digest(states: list[JointState]) -> str:
    h = hashlib.sha256()
    for s in states:
        h.update(struct.pack('<qq', s.header.stamp.sec, s.header.stamp.nanosec))
        h.update(np.asarray(list(s.position) + list(s.velocity) + list(s.effort)).tobytes())
    return h.hexdigest()


def test_lockstep_two_runs_identical(context):
    steps_a, state_a, states_a, counters_a = _run_lockstep(context, 0.5)
    steps_b, state_b, states_b, counters_b = _run_lockstep(context, 0.5)
    assert steps_a == steps_b == 1000
    # Every state 0..1000 published exactly once, in order, stamped k * 0.5 ms.
    stamps = [s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in states_a]
    assert stamps == [k * 500_000 for k in range(1001)]
    assert _digest(states_a) == _digest(states_b)
    np.testing.assert_array_equal(state_a, state_b)
    assert counters_a['stale'] == 0 and counters_a['rejected'] == 0


def test_lockstep_ignores_commands_for_wrong_step(context):
    plant = PlantNode(parameter_overrides={'clock_mode': 'lockstep'}, context=context)
    responder = Responder(context, answer=False)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(plant)
    ex.add_node(responder.node)
    assert spin_until(ex, lambda: len(responder.states) == 1, 20.0)
    first = responder.states[0]
    wrong = JointState().header.stamp
    wrong.nanosec = 500_000 * 7
    responder.send(wrong, 0.5)
    spin_until(ex, lambda: plant.stale >= 1, 5.0)
    assert plant.stale == 1 and plant.sim.step_index == 0
    responder.send(first.header.stamp, 0.5)
    assert spin_until(ex, lambda: plant.sim.step_index == 1, 5.0)
    plant.destroy_node()
    responder.node.destroy_node()


def test_lockstep_missing_command_times_out(context):
    plant = PlantNode(parameter_overrides={'clock_mode': 'lockstep', 'lockstep_timeout_s': 0.3},
                      context=context)
    responder = Responder(context, answer=False)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(plant)
    ex.add_node(responder.node)
    assert spin_until(ex, plant.finished.done, 20.0), 'lockstep timeout never fired'
    assert plant.finished.result() is False
    assert 'lockstep_timeout_s' in plant.error
    plant.destroy_node()
    responder.node.destroy_node()


def _plant_process(*params: str) -> subprocess.Popen:
    """The plant executable in its own process, as deployed (no GIL shared with the test)."""
    args = [sys.executable, '-m', 'dz_plant.ros.plant_node', '--ros-args', '-p',
            'clock_mode:=realtime']
    for p in params:
        args += ['-p', p]
    return subprocess.Popen(args, env=dict(os.environ, PYTHONPATH=str(ROOT)),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _stop(proc: subprocess.Popen) -> str:
    return stop_with_sigint(proc)[1]


@pytest.mark.realtime
def test_realtime_rate_about_2khz(context):
    """An independent subscriber in another process counts joint states: about 2 kHz."""
    proc = _plant_process('wait_for_commander:=false', 'duration_s:=4.0')
    node = Node('rate_probe', context=context)
    arrivals: list[int] = []
    stamps: list[int] = []

    def on_state(msg: JointState) -> None:
        arrivals.append(time.monotonic_ns())
        stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)

    node.create_subscription(JointState, 'joint_states', on_state, STATE_QOS)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    spinner = DirectSpinner(ex, hot_subscriptions([node], ('joint_states',)), idle_after_s=0.0)
    try:
        spinner.spin_until(lambda: proc.poll() is not None or len(arrivals) > 7000)
    finally:
        err = _stop(proc)
        node.destroy_node()
    assert len(arrivals) > 2000, err
    a = np.array(arrivals[1000:])  # skip discovery and start-up
    rate = (len(a) - 1) / ((a[-1] - a[0]) * 1e-9)
    # Loose bound: the machine is shared; dz-bench measures the real figure.
    assert 1600.0 < rate < 2400.0, rate
    # Physics time is exact: every stamp is k * 0.5 ms, strictly increasing, none skipped.
    d = np.diff(np.array(stamps))
    assert np.all(d == 500_000), np.unique(d)


@pytest.mark.realtime
def test_watchdog_torque_off_and_resume(context):
    """No command for command_timeout_s: torque off (diagnostics say so); commands resume it."""
    proc = _plant_process('command_timeout_s:=0.05')
    # A realtime commander takes the newest state only: working through a reliable backlog
    # oldest first, its answers would be stale (older than max_command_age) and never applied.
    responder = Responder(context, volts=lambda ns: 0.5, qos=REALTIME_QOS)
    watchdog: list[str] = []

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            if 'watchdog' in values:
                watchdog.append(values['watchdog'])

    responder.node.create_subscription(DiagnosticArray, 'diagnostics', on_diag, 10)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(responder.node)
    try:
        assert spin_until(ex, lambda: watchdog[-1:] == ['ok'] and len(responder.states) > 500,
                          30.0), (watchdog, len(responder.states))
        responder.answer = False
        assert spin_until(ex, lambda: watchdog[-1:] == ['torque_off'], 10.0), watchdog
        # Torque off: the torque sensor sees only its noise (0.02 N m), not DZ(0.5 V) = 15 N m.
        n = len(responder.states)
        assert spin_until(ex, lambda: len(responder.states) > n + 50, 10.0)
        assert abs(np.mean([s.effort[0] for s in responder.states[-50:]])) < 0.05
        responder.answer = True
        assert spin_until(ex, lambda: watchdog[-1:] == ['ok'], 10.0), watchdog
    finally:
        _stop(proc)
        responder.node.destroy_node()


@pytest.mark.parametrize('cmd', [
    dict(volts=float('nan')), dict(volts=float('inf')), dict(volts=[0.1, 0.2]),
    dict(volts=[]), dict(volts=0.1, name='elbow'),
])
def test_bad_commands_rejected_and_never_integrated(context, cmd):
    plant = PlantNode(parameter_overrides={'clock_mode': 'lockstep'}, context=context)
    responder = Responder(context, answer=False)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(plant)
    ex.add_node(responder.node)
    assert spin_until(ex, lambda: len(responder.states) == 1, 20.0)
    x0 = plant.sim.state
    responder.send(responder.states[0].header.stamp, cmd['volts'], cmd.get('name'))
    assert spin_until(ex, lambda: plant.rejected == 1, 5.0)
    spin_until(ex, lambda: False, 0.1)
    assert plant.sim.step_index == 0
    np.testing.assert_array_equal(plant.sim.state, x0)
    plant.destroy_node()
    responder.node.destroy_node()


def test_lock_rotor_service_freezes_shaft(context):
    plant = PlantNode(parameter_overrides={'clock_mode': 'lockstep'}, context=context)
    responder = Responder(context, volts=lambda ns: 1.0)
    client_node = Node('lock_client', context=context)
    client = client_node.create_client(SetBool, 'plant/lock_rotor')
    ex = SingleThreadedExecutor(context=context)
    for n in (plant, responder.node, client_node):
        ex.add_node(n)
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(SetBool.Request(data=True))
    assert spin_until(ex, future.done, 10.0) and future.result().success
    assert spin_until(ex, lambda: len(responder.states) > 50, 20.0)
    positions = [s.position[0] for s in responder.states[-40:]]
    efforts = [s.effort[0] for s in responder.states[-40:]]
    plant.destroy_node()
    responder.node.destroy_node()
    client_node.destroy_node()
    assert np.ptp(positions) == 0.0
    # Torque sensor reads DZ(1 V) = 36.65 (1 - 0.082) N m plus 0.02 N m noise.
    assert abs(np.mean(efforts) - 36.65 * (1.0 - 0.082)) < 0.02


@pytest.mark.parametrize('param,value,message', [
    ('deadzone.m_p', -1.0, 'deadzone.m_p'),
    ('deadzone.b_p', 0.0, 'deadzone.b_p'),
    ('deadzone.b_n', 0.01, 'deadzone.b_n'),
    ('model', 'bicycle', 'model'),
    ('rate_hz', 1e6, 'rate_hz'),
    ('clock_mode', 'sometimes', 'clock_mode'),
    ('physics.inertia', 0.0, 'physics.inertia'),
    ('sensors.dac_bits', 64, 'sensors.dac_bits'),
    ('nonsense_key', 1.0, 'nonsense_key'),
])
def test_bad_parameters_stop_node_naming_them(context, param, value, message):
    with pytest.raises(ParameterError, match=message.replace('.', r'\.')):
        PlantNode(parameter_overrides={param: value}, context=context)


def test_executable_exits_nonzero_on_bad_parameter(tmp_path):
    params = tmp_path / 'bad.yaml'
    params.write_text('plant:\n  ros__parameters:\n    deadzone.m_p: -3.0\n')
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, '-m', 'dz_plant.ros.plant_node', '--ros-args',
                           '--params-file', str(params)], capture_output=True, text=True,
                          timeout=60, env=env)
    assert proc.returncode == 2, proc.stderr
    assert 'deadzone.m_p' in proc.stderr
