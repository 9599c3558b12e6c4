"""Platform baseline of the realtime loop's own mechanism: a 2 kHz raw-CDR round trip between
two rclpy processes on one CPU, placed as the plant and the controller are, with no physics,
no control law, no recorder and no analysis topic.

dz-bench's sleep-loop baseline says whether the host wakes a thread on time. This one says
what the host gives the loop's transport: where this bare round trip is slow or late at 2 kHz,
no design of the nodes' own work can do better, and the realtime figures are read against it.
The issue's prototype of this mechanism measured latency p50 63-77 us on the host the targets
were set on; session 8's host gave 292 us, and there the full loop's two processes took
95-98% of their CPU and did not hold (docs/RELIABILITY.md).

The pinger is a child process (``python -m dz_control.ros.round_trip ping``) whose loop thread
has the plant tick's priority (80, DDS threads 84); the echo, its child, has the controller's
(85, DDS threads 90). Both are pinned to the last CPU. Where the host refuses
the placement it runs unplaced and says so in ``placement``.
"""
from __future__ import annotations

import json
import struct
import subprocess
import sys
import threading
import time
from typing import Any

import numpy as np

from dz_plant.config import plant_defaults

__all__ = ['ROUND_TRIP_FIGURES', 'platform_round_trip']

#: The numeric figures of :func:`platform_round_trip`.
ROUND_TRIP_FIGURES = ('on_time_ratio', 'latency_p50_us', 'latency_p99_us', 'jitter_p99_us',
                      'cpu_percent')

#: This module, for its child processes (``__name__`` is ``'__main__'`` in a child run with -m).
_MODULE = 'dz_control.ros.round_trip'
_PERIOD_NS = 500_000
#: The plant's default spin margin: the round trip waits as the tick does (it was a 50 us copy
#: of its own, left behind when the plant's default became 20 us).
_MARGIN_NS = int(plant_defaults()['spin_margin_us'].default * 1000)
#: The ping's sequence number, in the stamp of a one-joint JointState (after the 4-byte CDR
#: header): the bytes on the wire are the loop's own (76 bytes).
_SEQ = struct.Struct('<q')


def _template() -> bytes:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    msg = JointState(name=['motor'], position=[0.0], velocity=[0.0], effort=[0.0])
    return serialize_message(msg)


def _ping_bytes(template: bytes, seq: int) -> bytes:
    data = bytearray(template)
    _SEQ.pack_into(data, 4, seq)
    return bytes(data)  # Publisher.publish takes bytes, not bytearray


def _seq(data: bytes) -> int:
    return int(_SEQ.unpack_from(data, 4)[0])


def _node(name: str) -> tuple[Any, Any, Any, Any, Any]:
    """rclpy, a private context, a node on it, the message type and the loop's QoS."""
    import rclpy
    from sensor_msgs.msg import JointState

    from dz_plant.ros.qos import REALTIME_QOS
    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    node = rclpy.create_node(name, context=context)
    return rclpy, context, node, JointState, REALTIME_QOS


def _echo(seconds: float) -> int:
    """The child: answer each ping with the same bytes, for ``seconds`` after the first."""
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    from dz_plant.ros.take import take, wait_for_data
    from dz_plant.rt import apply_placement, freeze_heap
    rclpy, context, node, msg_type, qos = _node('dz_bench_echo')
    pub = node.create_publisher(msg_type, 'dz_bench/pong', qos)
    sub = node.create_subscription(msg_type, 'dz_bench/ping', lambda _m: None, qos, raw=True)
    waitset = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, context.handle)
    freeze_heap()
    first = None
    placed = 0
    while first is None or time.monotonic() - first < seconds + 2.0:
        taken = take(sub)
        if taken is None:
            wait_for_data(context, waitset, (sub,), 5_000_000)
            continue
        pub.publish(taken[0])
        if first is None:
            first = time.monotonic()
        if placed < 3 and time.monotonic() - first > 0.5 * placed:
            # As the controller: placed after the peer matched, again as discovery adds threads.
            apply_placement([threading.get_native_id()], 85, 90, -1)
            placed += 1
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    return 0


def platform_round_trip(seconds: float = 5.0) -> dict[str, Any]:
    """Run the bare round trip at 2 kHz for ``seconds`` and report it as the loop is reported.

    Both sides are child processes (``python -m dz_control.ros.round_trip``): the placement
    sets every thread of a process, so the caller's own threads must not be in one (a first
    version pinged from the calling thread, and left dz-bench's whole process under
    SCHED_FIFO on the loop's CPU for the runs after it).

    Returns:
        ``on_time_ratio`` (ticks whose pong came back before the next tick), ``latency_p50_us``
        / ``latency_p99_us`` (ping publish to pong taken), ``jitter_p99_us`` (tick lateness),
        ``cpu_percent`` of the pinging process, ``placement`` (what the host refused, or
        ``'ok'``), or ``error`` when the echo never answered.
    """
    try:
        done = subprocess.run([sys.executable, '-m', _MODULE, 'ping', str(seconds)],
                              capture_output=True, text=True, timeout=seconds + 60.0,
                              check=False)
    except subprocess.TimeoutExpired:
        return {'error': f'the round trip did not end within {seconds + 60.0:.0f} s'}
    lines = done.stdout.strip().splitlines()
    try:
        result = json.loads(lines[-1]) if lines else None
    except ValueError:
        result = None
    if not isinstance(result, dict):
        return {'error': f'the round trip exited {done.returncode} without figures: '
                         + (done.stderr.strip().splitlines() or ['no output'])[-1]}
    return result


def _ping(seconds: float) -> dict[str, Any]:
    """The pinging child: start the echo, match, warm the path, run the loop."""
    from dz_plant.ros.take import take
    child = subprocess.Popen([sys.executable, '-m', _MODULE, 'echo', str(seconds)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rclpy, context, node, msg_type, qos = _node('dz_bench_ping')
    pub = node.create_publisher(msg_type, 'dz_bench/ping', qos)
    sub = node.create_subscription(msg_type, 'dz_bench/pong', lambda _m: None, qos, raw=True)
    result: dict[str, Any] = {}
    try:
        deadline = time.monotonic() + 30.0
        while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
            if time.monotonic() > deadline or child.poll() is not None:
                return {'error': 'the echo process never matched'}
            time.sleep(0.01)
        # Warm the path (discovery of the reverse direction) before counting.
        template = _template()
        seq = 0
        answered = False
        while not answered and time.monotonic() < deadline:
            seq += 1
            pub.publish(_ping_bytes(template, -seq))
            time.sleep(0.01)
            answered = take(sub) is not None
        if not answered:
            return {'error': 'the echo process never answered'}
        result = _ping_loop(context, pub, sub, template, seconds)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        try:
            child.wait(timeout=seconds + 10.0)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
    return result


def _ping_loop(context: Any, pub: Any, sub: Any, template: bytes,
               seconds: float) -> dict[str, Any]:
    """The pinging loop, in this (child) process's main thread: placed as the plant's tick."""
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    from dz_plant.ros.take import take, wait_for_data
    from dz_plant.rt import apply_placement, freeze_heap, wait_until
    notes = apply_placement([threading.get_native_id()], 80, 84, -1)
    freeze_heap()
    waitset = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, context.handle)
    n = int(seconds * 1e9 // _PERIOD_NS)
    sent = np.zeros(n, np.int64)
    back = np.full(n, -1, np.int64)
    on_time = np.zeros(n, bool)
    late = np.zeros(n, np.int64)
    cpu0 = time.process_time()
    start = time.monotonic_ns() + _PERIOD_NS
    for k in range(n):
        deadline = start + k * _PERIOD_NS
        # As the plant's tick: wait for the answer to the last ping, sleep to the margin,
        # spin to the deadline.
        while k and back[k - 1] < 0:
            taken = take(sub)
            if taken is not None:
                i = _seq(taken[0])
                if 0 <= i < n:
                    back[i] = time.monotonic_ns()
                continue
            remaining = deadline - _MARGIN_NS - time.monotonic_ns()
            if remaining <= 0:
                break
            wait_for_data(context, waitset, (sub,), remaining)
        late[k] = wait_until(deadline, _MARGIN_NS) - deadline
        if k:
            on_time[k - 1] = back[k - 1] >= 0
        sent[k] = time.monotonic_ns()
        pub.publish(_ping_bytes(template, k))
        if k == 1000:  # discovery threads made after the first placement
            notes = apply_placement([threading.get_native_id()], 80, 84, -1)
    cpu = time.process_time() - cpu0
    wall = (time.monotonic_ns() - start) * 1e-9
    ok = back >= 0
    lat = (back[ok] - sent[ok]) / 1e3
    return {'on_time_ratio': float(on_time[:-1].mean()),
            'latency_p50_us': float(np.percentile(lat, 50)) if lat.size else None,
            'latency_p99_us': float(np.percentile(lat, 99)) if lat.size else None,
            'jitter_p99_us': float(np.percentile(late / 1e3, 99)),
            'cpu_percent': round(100.0 * cpu / wall, 1),
            'placement': '; '.join(notes) or 'ok'}


def main(argv: list[str]) -> int:
    """``python -m dz_control.ros.round_trip ping|echo SECONDS`` (the two child processes)."""
    role, seconds = argv[0], float(argv[1])
    if role == 'echo':
        return _echo(seconds)
    print(json.dumps(_ping(seconds), allow_nan=False), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
