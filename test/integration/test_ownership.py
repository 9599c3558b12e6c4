"""Command ownership (issue 14, attack 5): one commander drives the plant, the controller
follows one plant, and a second dz-run on the domain is refused.

The rogue answers every state with the right joint name and stamp and a wrong voltage
(1e308 V, or a plausible 5 V), as the outside tester's did. It joins a running loop (it
answers from sample :data:`JOIN_STEP` on), so the real controller owns the drive first.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from dz_control.ros.compose import run_scenario
from dz_control.ros.controller_node import ANALYSIS_FIELDS, ControllerNode
from dz_control.scenario import load_scenario
from dz_plant.drive import CommandGate
from dz_plant.errors import EXIT_PARAMETER
from dz_plant.ros.cdr import JointStateLayout
from dz_plant.ros.plant_node import PlantNode
from dz_plant.ros.qos import STATE_QOS

from .conftest import realtime_host_or_skip

ROOT = Path(__file__).resolve().parents[2]
JOIN_STEP = 100
PERIOD_NS = 500_000
NORMAL_RMSE = 2.9e-5  # pmsm, AFRC + smooth inverse, lockstep (docs/RELIABILITY.md)
ERROR = ANALYSIS_FIELDS.index('error')

ROGUE = '''
import sys, rclpy
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from dz_plant.ros.cdr import JointStateLayout
volts, join_ns, wait_seen = float(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
rclpy.init()
node = Node('rogue')
layout = JointStateLayout(['motor'], 0, 0, 1)
pub = []
seen = [0]
def on_command(data):
    if not pub:
        seen[0] += 1  # the loop's own commands: the rogue has published nothing yet
def on_state(data):
    stamp = JointStateLayout.stamp_ns(data)
    # wait_seen > 0: it joins a loop that runs, once it has seen the controller command the
    # drive that many times; 0: it answers from the plant's first state, racing the controller
    # for the drive's first command.
    if not pub and seen[0] >= wait_seen:
        pub.append(node.create_publisher(JointState, 'drive/command', 10))
    if pub and stamp >= join_ns:
        pub[0].publish(layout.encode(stamp, effort=(volts,)))
node.create_subscription(JointState, 'drive/command', on_command, qos_profile_sensor_data,
                         raw=True)
node.create_subscription(JointState, 'joint_states', on_state, qos_profile_sensor_data,
                         raw=True)
print('rogue up', flush=True)
try:
    rclpy.spin(node)
except BaseException:
    pass
'''


def _sections(duration: float, clock_mode: str = 'lockstep',
              loop_link: bool = True) -> dict[str, dict[str, Any]]:
    sections = load_scenario('pmsm')
    sections['plant'].update(clock_mode=clock_mode, duration_s=duration)
    sections['run'].update(duration_s=duration, loop_link=loop_link)
    return sections


class _Rogue:
    """An in-process rogue commander that answers each state (from JOIN_STEP on) before the
    controller can: it publishes its answer right after the plant publishes the state (an
    executor's order among nodes is not defined, so a rogue in the executor may or may not
    come first)."""

    def __init__(self, context: Any, volts: float, join_step: int = JOIN_STEP) -> None:
        self.node = Node('rogue', context=context)
        self.join_ns = join_step * PERIOD_NS
        self.layout = JointStateLayout(['motor'], 0, 0, 1)
        self.volts = volts
        self.sent = 0
        self.pub = self.node.create_publisher(JointState, 'drive/command', STATE_QOS)

    def follow(self, plant: PlantNode) -> None:
        publish = plant._state_pub.publish

        def publish_then_answer(msg: JointState) -> None:
            publish(msg)
            self.answer(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)

        plant._state_pub.publish = publish_then_answer  # type: ignore[method-assign]

    def answer(self, stamp: int) -> None:
        if stamp >= self.join_ns:
            self.pub.publish(self.layout.encode(stamp, effort=(self.volts,)))
            self.sent += 1


def _lockstep_loop(context: Any, *, volts: float | None = None, second_plant: bool = False,
                   duration: float = 1.0, join_step: int = JOIN_STEP,
                   commander: str = '') -> dict[str, Any]:
    """Plant + controller (+ a rogue answering each state first from ``join_step``; + a
    second plant joining at JOIN_STEP), lockstep, one executor, the plant's ``commander``
    as given. Returns the figures."""
    sections = _sections(duration)
    sections['plant']['commander'] = commander
    ex = SingleThreadedExecutor(context=context)
    errors: list[float] = []
    collector = Node('collector', context=context)

    def on_analysis(msg: JointState) -> None:
        if msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec < duration * 1e9:
            errors.append(msg.position[ERROR])

    collector.create_subscription(JointState, 'controller/analysis', on_analysis, STATE_QOS)
    rogue = _Rogue(context, volts, join_step) if volts is not None else None
    nodes: list[Any] = [collector] + ([rogue.node] if rogue else [])
    controller = ControllerNode(parameter_overrides=dict(sections['controller'],
                                                         clock_mode='lockstep'),
                                context=context)
    plant = PlantNode(parameter_overrides=sections['plant'], context=context)
    nodes += [controller, plant]
    if rogue is not None:
        rogue.follow(plant)
    claims: list[bytes | None] = []
    claim = CommandGate.claim

    def recording_claim(gate: CommandGate, publisher: bytes | None, now_ns: int) -> None:
        claims.append(publisher)
        claim(gate, publisher, now_ns)

    other: PlantNode | None = None
    try:
        CommandGate.claim = recording_claim  # type: ignore[method-assign]
        for n in nodes:
            ex.add_node(n)
        deadline = time.monotonic() + 60.0
        while not plant.finished.done() and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
            if second_plant and other is None and plant.sim.step_index >= JOIN_STEP:
                other = PlantNode('plant2', parameter_overrides=dict(
                    sections['plant'], lockstep_timeout_s=0.0), context=context)
                nodes.append(other)
                ex.add_node(other)
        assert plant.finished.done(), f'lockstep stalled at step {plant.sim.step_index}'
        until = time.monotonic() + 2.0
        while len(errors) < plant.sim.step_index and time.monotonic() < until:
            ex.spin_once(timeout_sec=0.01)
        figures = plant.figures()
        ctrl = controller.figures()
        commander = [bytes(i.endpoint_gid[:16]) for i in
                     collector.get_publishers_info_by_topic('/drive/command')
                     if i.node_name == 'controller']
    finally:
        CommandGate.claim = claim  # type: ignore[method-assign]
        for n in nodes:
            n.destroy_node()
    rmse = math.sqrt(sum(e * e for e in errors) / len(errors))
    return {'plant': figures, 'controller': ctrl, 'rmse': rmse, 'errors': len(errors),
            'claims': set(claims), 'commander': commander,
            'rogue_sent': rogue.sent if rogue else 0, 'plant_error': plant.error}


@pytest.mark.parametrize('volts', [1e308, 5.0])
def test_lockstep_rogue_commands_are_foreign_and_never_applied(context, volts):
    out = _lockstep_loop(context, volts=volts)
    plant = out['plant']
    assert plant['step'] == 2000 and out['errors'] == 2000, out
    # Every rogue command was counted foreign (it answers first, each state from JOIN_STEP on).
    assert out['rogue_sent'] >= 2000 - JOIN_STEP, out
    # (its answer to the final state, after the run, is not looked at)
    assert out['rogue_sent'] - 1 <= plant['foreign_commands'] <= out['rogue_sent'], out
    assert plant['stale_commands'] == 0 and plant['rejected_commands'] == 0, plant
    # Only the controller's commands were ever applied.
    assert out['claims'] == set(out['commander']) and len(out['commander']) == 1, out
    assert plant['command_owner'] == out['commander'][0].hex()
    assert out['rmse'] < 1.5 * NORMAL_RMSE, out


def test_a_rogue_answering_from_the_start_never_owns_a_named_commanders_drive(context):
    """The rogue answers state 0 first, before the controller: first come, it would own the
    drive (the next test); with the plant's ``commander`` naming the controller (as dz-run
    sets it) its every command is foreign and only the controller's GID is ever applied."""
    out = _lockstep_loop(context, volts=1e308, join_step=0, commander='controller')
    plant = out['plant']
    assert plant['step'] == 2000 and out['errors'] == 2000, out
    assert out['rogue_sent'] - 1 <= plant['foreign_commands'] <= out['rogue_sent'], out
    assert out['rogue_sent'] >= 2000, out
    assert out['claims'] == set(out['commander']) and len(out['commander']) == 1, out
    assert out['rmse'] < 1.5 * NORMAL_RMSE, out


def test_first_come_a_rogue_answering_from_the_start_owns_the_drive(context):
    """The control experiment of the test above: no commander named, the rogue's answer to
    state 0 comes first and it owns the drive (the lockstep plant applies one answer per
    state, so the controller's are the foreign ones)."""
    out = _lockstep_loop(context, volts=5.0, join_step=0, commander='')
    assert out['commander'][0] not in out['claims'], out
    assert out['rmse'] > 1000 * NORMAL_RMSE, out


def test_lockstep_without_ownership_the_rogue_drives(context, monkeypatch):
    """The control experiment: with the ownership rule switched off the same rogue takes the
    drive (this is what the tests above would see without it)."""
    monkeypatch.setattr(CommandGate, 'is_foreign', lambda self, *a: False)
    out = _lockstep_loop(context, volts=1e308)
    assert out['rmse'] > 1000 * NORMAL_RMSE, out


def test_second_plant_is_counted_foreign_by_the_controller(context):
    out = _lockstep_loop(context, second_plant=True)
    ctrl = out['controller']
    # plant2 publishes its state 0 (and nothing more: it never gets an answer).
    assert ctrl['foreign_states'] >= 1, ctrl
    assert ctrl['resets'] == 0, ctrl  # its older stamp did not reset the controller
    assert out['plant']['step'] == 2000 and out['plant_error'] is None, out
    assert out['rmse'] < 1.5 * NORMAL_RMSE, out


def test_controller_diagnostics_warn_on_foreign_states(context):
    from diagnostic_msgs.msg import DiagnosticStatus
    controller = ControllerNode(parameter_overrides={'clock_mode': 'lockstep'},
                                context=context)
    levels: list[tuple[int, str]] = []
    orig = controller._diag_pub.publish
    controller._diag_pub.publish = lambda msg: (levels.append(
        (msg.status[0].level, msg.status[0].message)), orig(msg))[1]
    try:
        layout = JointStateLayout(['motor'], 1, 1, 1)
        controller._on_state(layout.encode(0, (0.0,), (0.0,), (0.0,)),
                             {'publisher_gid': b'P' * 16})
        controller._on_state(layout.encode(PERIOD_NS, (0.0,), (0.0,), (0.0,)),
                             {'publisher_gid': b'Q' * 16})
        assert (controller.answered, controller.foreign_states) == (1, 1)
        controller.publish_diagnostics()
        assert levels[-1][0] == DiagnosticStatus.WARN and 'another' in levels[-1][1], levels
        controller.publish_diagnostics()
        assert levels[-1][0] == DiagnosticStatus.OK, levels  # nothing new: back to OK
    finally:
        controller.destroy_node()


def _start_rogue(volts: float, join_ns: int, wait_seen: int = 50) -> subprocess.Popen[str]:
    proc = subprocess.Popen([sys.executable, '-c', ROGUE, str(volts), str(join_ns),
                             str(wait_seen)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == 'rogue up'
    return proc


def _stop(proc: subprocess.Popen[str]) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


@pytest.mark.realtime
@pytest.mark.parametrize('loop_link', [True, False], ids=['link', 'dds'])
def test_realtime_rogue_commands_are_foreign_and_never_applied(loop_link):
    """dz-run's realtime composition (plant and controller processes, the reset at sample
    0) beside a rogue process that joins once the plant streams. On the loop link the plant
    reads no DDS command at all: the rogue is not even heard (0 foreign); through DDS its
    commands are foreign."""
    realtime_host_or_skip()  # judged by tracking: the loop must hold
    rogue = _start_rogue(1e308, 0)
    cpus = os.sched_getaffinity(0)
    try:
        result = run_scenario('pmsm', _sections(3.0, 'realtime', loop_link),
                              stall_timeout_s=20.0)
    finally:
        _stop(rogue)
    # The run pinned this process off the realtime CPU and gave its CPUs back at the end (kept,
    # they made every later child of this session inherit one CPU).
    assert os.sched_getaffinity(0) == cpus
    rt = result.summary['realtime']
    # The rogue answers the states it sees (best effort, its own CPU): 496-5,378 of 6,000
    # measured in 4 runs.
    if loop_link:
        assert rt['foreign_commands'] == 0, rt
    else:
        assert rt['foreign_commands'] > 100, rt
    assert result.summary['foreign_commands'] == rt['foreign_commands']
    # Loose: realtime tracking is host-bound (0.92-1.00x lockstep measured on a quiet host);
    # the rogue driving gives about 1 rad.
    assert result.summary['tracking_rmse'] < 3 * NORMAL_RMSE, (result.summary, rt)


@pytest.mark.realtime
def test_realtime_rogue_racing_from_the_start_never_owns_the_drive():
    """A rogue already answering when the plant starts: before the named commander it won the
    drive's first command 3 of 4 times and drove the motor to 250 rad unfaulted. dz-run names
    its controller to the plant, so the rogue's commands are foreign from the first one."""
    realtime_host_or_skip()  # judged by tracking: the loop must hold
    rogue = _start_rogue(5.0, 0, wait_seen=0)
    try:
        # Through DDS: on the loop link (the default) the plant reads no DDS command at all.
        result = run_scenario('pmsm', _sections(3.0, 'realtime', loop_link=False),
                              stall_timeout_s=20.0)
    finally:
        _stop(rogue)
    rt = result.summary['realtime']
    assert rt['foreign_commands'] > 100, rt
    assert result.summary['tracking_rmse'] < 3 * NORMAL_RMSE, (result.summary, rt)


def test_second_dz_run_on_the_domain_is_refused():
    env = dict(os.environ)
    first = subprocess.Popen(
        [sys.executable, '-m', 'dz_control.tools.run', 'pmsm', '--duration', '600',
         '--no-record'], cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE, text=True)
    try:
        # Wait until the first run's plant and controller are on the graph.
        import rclpy
        from rclpy.context import Context
        ctx = Context()
        rclpy.init(context=ctx)
        probe = Node('probe', context=ctx)
        deadline = time.monotonic() + 60.0
        while not probe.get_publishers_info_by_topic('/joint_states'):
            assert first.poll() is None, first.stderr.read() if first.stderr else ''
            assert time.monotonic() < deadline, 'the first dz-run never started'
            time.sleep(0.1)
        probe.destroy_node()
        rclpy.shutdown(context=ctx)
        second = subprocess.run(
            [sys.executable, '-m', 'dz_control.tools.run', 'pmsm', '--duration', '1',
             '--no-record'], cwd=ROOT, env=env, capture_output=True, text=True, timeout=60,
            check=False)
        assert second.returncode == EXIT_PARAMETER, second.stdout + second.stderr
        assert 'ROS_DOMAIN_ID' in second.stderr and 'Traceback' not in second.stderr
        assert 'publishes /joint_states' in second.stderr, second.stderr
        assert first.poll() is None  # the first run is undisturbed
    finally:
        first.terminate()
        try:
            first.wait(timeout=10)
        except subprocess.TimeoutExpired:
            first.kill()
            first.wait()


def _feed(controller: ControllerNode, steps: range, position: float) -> int | None:
    """Feed states at 2 kHz with the rotor held at ``position``; the step of the trip."""
    layout = JointStateLayout(['motor'], 1, 1, 1)
    for k in steps:
        controller._on_state(layout.encode(k * PERIOD_NS, (position,), (0.0,), (0.0,)),
                             {'publisher_gid': b'P' * 16})
        if controller.fault is not None:
            return k
    return None


def test_a_loop_that_never_captures_faults_after_capture_timeout(context):
    """The drive does not follow (a rogue owns it, or the law has the wrong sign): the error
    never comes inside the limit, so the capture never arms the limit; capture_timeout_s
    bounds that (before it, such a loop ran to 250 rad unfaulted)."""
    controller = ControllerNode(parameter_overrides=dict(
        load_scenario('pmsm')['controller'], clock_mode='lockstep', capture_timeout_s=1.0),
        context=context)
    try:
        tripped = _feed(controller, range(0, 4000), 1.0)  # 1 rad off: |e| ~ 1 > 0.05
        assert tripped is not None and abs(tripped - 2000) <= 2, tripped
        assert 'never captured' in controller.fault
    finally:
        controller.destroy_node()


def test_after_a_plant_reset_the_limit_is_armed_at_once(context):
    controller = ControllerNode(parameter_overrides=dict(
        load_scenario('pmsm')['controller'], clock_mode='lockstep'), context=context)
    try:
        assert _feed(controller, range(100, 110), 0.0) is None
        # The plant went back to sample 0 (dz-run's reset) and the rotor is 1 rad off.
        assert _feed(controller, range(0, 10), 1.0) == 0
        assert 'never captured' not in controller.fault
    finally:
        controller.destroy_node()


def test_a_pull_in_inside_the_limit_does_not_arm_it_a_capture_does(context):
    """Joining a streaming plant the loop pulls in; inside the limit but outside the capture
    band (a tenth of it) it is not captured, so its overshoot does not trip (it did: 0.0509
    against 0.05 before sample 0). Captured, the same excursion trips."""
    from dz_control.ros.controller_node import CAPTURE_SAMPLES
    controller = ControllerNode(parameter_overrides=dict(
        load_scenario('pmsm')['controller'], clock_mode='lockstep'), context=context)
    limit = controller.following_error_limit
    try:
        k = 0
        for error in [0.9 * limit] * 300 + [1.02 * limit] * 10:  # pull-in, then overshoot
            controller._check_following_error(error, k * PERIOD_NS)
            k += 1
        assert controller.fault is None
        for error in [0.05 * limit] * CAPTURE_SAMPLES + [1.02 * limit]:
            controller._check_following_error(error, k * PERIOD_NS)
            k += 1
        assert controller.fault is not None and 'never captured' not in controller.fault
    finally:
        controller.destroy_node()


def test_states_skipped_before_the_capture_do_not_count_towards_it(context):
    """A controller that skips states (not keeping up: a realtime start before placement) has
    its answers come too late for the plant, which stays torque off; an error inside the band
    then is no capture. Counted so, the limit armed on the idle motor and tripped before the
    run started (2 of 8 realtime starts)."""
    from dz_control.ros.controller_node import CAPTURE_SAMPLES
    controller = ControllerNode(parameter_overrides=dict(
        load_scenario('pmsm')['controller'], clock_mode='lockstep', capture_timeout_s=60.0),
        context=context)
    layout = JointStateLayout(['motor'], 1, 1, 1)
    law = controller.law
    compute = law.compute_values

    def on_reference(*args):   # the error the law reports: 0, inside the band throughout
        out = list(compute(*args))
        out[4] = 0.0
        return out

    law.compute_values = on_reference
    try:
        # Two states a period apart (the period is the smallest stamp step), then every other
        # one: inside the band all the way, yet nothing armed.
        for k in [0, *range(1, 4 * CAPTURE_SAMPLES, 2)]:
            controller._on_state(layout.encode(k * PERIOD_NS, (0.0,), (0.0,), (0.0,)),
                                 {'publisher_gid': b'P' * 16})
        assert controller.skipped_states >= CAPTURE_SAMPLES
        assert controller._captured < CAPTURE_SAMPLES
        # Keeping up (every state), the same loop captures.
        start = 4 * CAPTURE_SAMPLES
        assert _feed(controller, range(start, start + CAPTURE_SAMPLES + 5), 0.0) is None
        assert controller._captured == CAPTURE_SAMPLES
    finally:
        controller.destroy_node()
