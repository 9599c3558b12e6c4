"""``dz-analyze --replay`` in real executors (issue 15): header pacing of a lockstep bag,
``--clock``, lossless ``--fast`` toward a reliable subscriber in another process, topic names."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from dz_control.bag import BagReader, BagWriter, default_qos, typestore
from dz_control.ros.replay import replay_bag
from dz_control.tools.analyze import main as analyze
from dz_plant.ros.qos import stamp_to_ns
from test.unit.synthetic_run import write_run

from .conftest import spin_until

ROOT = Path(__file__).resolve().parents[2]
STEP_NS = 500_000
KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


def _lockstep_bag(path: Path, steps: int, speedup: float) -> Path:
    """What a lockstep run records: per plant step a /clock, a state and a command, all with
    the step's sim time, received ``speedup`` times faster than sim time runs."""
    store = typestore()
    JS = store.types['sensor_msgs/msg/JointState']
    CL = store.types['rosgraph_msgs/msg/Clock']
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    with BagWriter(path) as bag:
        clock = bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock', qos=[default_qos()])
        js = bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState', qos=[default_qos()])
        cmd = bag.add_topic('/drive/command', 'sensor_msgs/msg/JointState', qos=[default_qos()])
        for k in range(steps):
            sec, nsec = divmod(k * STEP_NS, 1_000_000_000)
            stamp = Time(sec=sec, nanosec=nsec)
            log = 1_700_000_000_000_000_000 + int(k * STEP_NS / speedup)
            bag.write(clock, log, store.serialize_cdr(CL(clock=stamp), CL.__msgtype__))
            state = JS(header=Header(stamp=stamp, frame_id=''), name=['motor'],
                       position=np.array([1e-3 * k]), velocity=np.zeros(1),
                       effort=np.zeros(1))
            bag.write(js, log + 2_000, store.serialize_cdr(state, JS.__msgtype__))
            bag.write(cmd, log + 20_000, store.serialize_cdr(state, JS.__msgtype__))
    return path


def _listen(context, topic: str, cls: type, qos: QoSProfile, replay_kw: dict, expect: int):
    """Replay in a thread into a subscriber of ``topic`` spun here until ``expect`` messages
    came (or 30 s); (arrivals as ``(monotonic s, message)``, the :class:`Replayed`)."""
    got: list[tuple[float, object]] = []
    node = Node('replay_test_listener', context=context)
    node.create_subscription(cls, topic, lambda m: got.append((time.monotonic(), m)), qos)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    done: list[object] = []
    worker = threading.Thread(target=lambda: done.append(replay_bag(wait_s=10.0, **replay_kw)))
    try:
        worker.start()
        spin_until(executor, lambda: not worker.is_alive() and len(got) >= expect, 30.0)
        worker.join(timeout=5)
    finally:
        node.destroy_node()
    assert done, 'the replay did not finish'
    return got, done[0]


def test_header_pacing_takes_the_sim_time_log_pacing_the_receive_time(context, tmp_path):
    # 0.8 s of sim time received in 0.8 / 8 = 0.1 s, as a fast lockstep run records it.
    bag = _lockstep_bag(tmp_path / 'ls', steps=1600, speedup=8.0)
    wall, last = {}, {}
    for pace in ('header', 'log'):
        started = time.monotonic()
        got, done = _listen(context, 'joint_states', JointState, KEEP_ALL,
                            {'path': bag, 'pace': pace, 'topics': ['joint_states']}, 1600)
        assert len(got) == 1600 and done.sent == 1600
        assert [stamp_to_ns(m.header.stamp) for _, m in got] == [
            k * STEP_NS for k in range(1600)]
        wall[pace], last[pace] = done.wall_s, got[-1][0] - started
    # Loose bounds: a loaded host may be late, never early. The arrivals hold the
    # subscriber's lag too (a Python executor takes about 5,000 messages/s): only the last
    # one's lower bound says something, that it did not come before its time.
    assert 0.75 < wall['header'] < 2.0 and last['header'] > 0.8, (wall, last)
    # The pacing itself, without a subscriber to acknowledge (reliable delivery to this Python
    # subscriber bounds a replay from below: 0.3 s for the 1,600 messages on a fast host,
    # 0.89 s on session 8's slow one, where log pacing then took as long as header pacing).
    alone = {pace: replay_bag(bag, pace=pace, topics=['joint_states'], wait_s=0.0).wall_s
             for pace in ('header', 'log')}
    assert 0.75 < alone['header'] < 2.0, alone
    assert alone['log'] < 0.5, alone  # 0.1 s of receive time; far from header's 0.8 s


def test_clock_is_published_at_the_stamps_and_the_recorded_clock_is_not(context, tmp_path):
    bag = _lockstep_bag(tmp_path / 'ls', steps=400, speedup=4.0)
    got, done = _listen(context, '/clock', Clock, KEEP_ALL,
                        {'path': bag, 'fast': True, 'clock': True}, 400)
    # One tick per step at its stamp: had the recorded /clock gone out too, each twice.
    assert [stamp_to_ns(m.clock) for _, m in got] == [k * STEP_NS for k in range(400)]
    assert done.clock_sent == 400 and done.clock_skipped == 400
    assert done.sent == 800   # the states and commands


_COUNTER = r'''
import importlib, json, sys, time
from collections import Counter
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from dz_control.bag import BagReader
bag, total = sys.argv[1], int(sys.argv[2])
rclpy.init()
node = rclpy.create_node('replay_counter')
qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                 reliability=ReliabilityPolicy.RELIABLE)
got = Counter()
for topic, msgtype in BagReader(bag).report.topics.items():
    pkg, _, name = msgtype.partition('/msg/')
    cls = getattr(importlib.import_module(pkg + '.msg'), name)
    node.create_subscription(cls, topic, lambda m, t=topic: got.update([t]), qos, raw=True)
executor = SingleThreadedExecutor()
executor.add_node(node)
print('ready', flush=True)
last, seen = time.monotonic(), 0
while sum(got.values()) < total and time.monotonic() - last < 5.0:
    executor.spin_once(timeout_sec=0.05)
    if sum(got.values()) != seen:
        last, seen = time.monotonic(), sum(got.values())
print(json.dumps(dict(got)), flush=True)
'''


def test_fast_replay_reaches_a_reliable_subscriber_in_another_process_whole(tmp_path):
    """The KEEP_LAST 1000 publisher of old lost 1% of this 1 s bag (60% of a 10 s one) to
    this subscriber; every message arrives now, or the replay counts what did not."""
    syn = write_run(tmp_path / 'run', duration_s=1.0)
    expected = Counter(m.topic for m in BagReader(syn.path).messages())
    total = sum(expected.values())
    proc = subprocess.Popen([sys.executable, '-c', _COUNTER, str(syn.path), str(total)],
                            stdout=subprocess.PIPE, text=True, cwd=ROOT,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)))
    try:
        assert proc.stdout.readline().strip() == 'ready'
        done = replay_bag(syn.path, fast=True, wait_s=20.0)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    got = json.loads(out.strip().splitlines()[-1])
    assert done.unacked == [] and done.sent == total - sum(done.dropped.values())
    assert {t: got.get(t, 0) + done.dropped.get(t, 0) for t in expected} == dict(expected)


def test_topics_without_slash_replay_and_unknown_ones_exit_2(tmp_path, capsys):
    syn = write_run(tmp_path / 'run', duration_s=0.15)   # 300 samples
    assert analyze(['--replay', str(syn.path), '--fast', '--topics', 'joint_states']) == 0
    out = capsys.readouterr().out
    assert 'replayed 300 messages' in out
    assert analyze(['--replay', str(syn.path), '--topics', 'joint_states', 'nope']) == 2
    err = capsys.readouterr().err
    assert "no topic 'nope'" in err and '/controller/analysis' in err and '/joint_states' in err
    assert 'Traceback' not in err


@pytest.mark.parametrize('pace', ['header', 'log'])
def test_cli_reports_the_pacing(tmp_path, capsys, pace):
    bag = _lockstep_bag(tmp_path / 'ls', steps=100, speedup=4.0)
    assert analyze(['--replay', str(bag), '--fast', '--pace', pace, '--clock']) == 0
    out = capsys.readouterr().out
    assert 'replayed 200 messages' in out   # the recorded /clock replaced by --clock
    assert ('header stamps of /clock' if pace == 'header' else 'paced by log time') in out
    # A tick at each new replayed time: a step's in header time, each message's in log time.
    ticks = 100 if pace == 'header' else 300
    assert f'published {ticks} /clock messages (the 100 recorded ones not republished)' in out


def test_a_best_effort_subscriber_is_warned_about_at_fast(context, tmp_path, capsys):
    from rclpy.qos import qos_profile_sensor_data   # best effort
    syn = write_run(tmp_path / 'run', duration_s=0.05)
    node = Node('best_effort_listener', context=context)
    node.create_subscription(JointState, 'joint_states', lambda m: None, qos_profile_sensor_data)
    try:
        assert analyze(['--replay', str(syn.path), '--fast', '--topics', 'joint_states']) == 0
    finally:
        node.destroy_node()
    assert 'best-effort subscribers on /joint_states' in capsys.readouterr().err


class _FullHistory:
    """A publisher whose history stays full for ``full`` publishes (rclpy raises RCLError, a
    RuntimeError, when Fast DDS's max_blocking_time runs out)."""

    def __init__(self, full: int, acked: bool = True) -> None:
        self.full, self.acked, self.sent, self.waits = full, acked, [], 0

    def publish(self, data: object) -> None:
        if self.full > 0:
            self.full -= 1
            raise RuntimeError('Failed to publish: cannot publish data')
        self.sent.append(data)

    def wait_for_all_acked(self, timeout: object) -> bool:
        self.waits += 1
        time.sleep(0.001)
        return self.acked


def test_a_full_history_is_waited_out_or_the_message_counted_as_dropped():
    from dz_control.ros import replay as rp
    pub = _FullHistory(full=3)
    assert rp._publish(pub, b'x', ack_timeout_s=5.0) and pub.sent == [b'x'] and pub.waits == 3
    stuck = _FullHistory(full=10**9)
    started = time.monotonic()
    assert not rp._publish(stuck, b'x', ack_timeout_s=0.1) and stuck.sent == []
    assert 0.1 <= time.monotonic() - started < 1.0
    assert rp._wait_acked({'/a': _FullHistory(0), '/b': _FullHistory(0, acked=False)},
                          0.05) == ['/b']


@pytest.mark.slow
@pytest.mark.realtime
def test_a_dz_run_lockstep_bag_replays_in_its_sim_time(tmp_path):
    """A real lockstep bag (dz-run's default): header pacing takes the run's 0.5 s of sim
    time, log pacing its (shorter, on a fast host) receive span."""
    from dz_control.tools.run import main as dz_run
    out = tmp_path / 'run'
    assert dz_run(['pmsm', '--duration', '0.5', '--out', str(out)]) == 0
    msgs = BagReader(out).read_all()
    clock_logs = [m.log_time for m in msgs if m.topic == '/clock']
    log_span_s = (clock_logs[-1] - clock_logs[0]) * 1e-9
    header = replay_bag(out, fast=False, wait_s=0.0, topics=['joint_states', 'clock'])
    assert header.pace == 'header' and header.reference == '/clock'
    assert header.sent == 2 * len(clock_logs) and not header.dropped
    assert 0.49 < header.wall_s < 1.5, header.wall_s
    log = replay_bag(out, fast=False, wait_s=0.0, pace='log', topics=['clock'])
    assert log.wall_s == pytest.approx(log_span_s, abs=0.25), (log.wall_s, log_span_s)
