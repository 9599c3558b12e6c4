"""Platform baseline of the realtime loop's own mechanism: a 2 kHz raw-CDR round trip between
two processes on one CPU, placed as the plant and the controller are, with no physics, no
control law, no recorder and no analysis topic; through rclpy (``transport='dds'``) or over
the loop link's pipes (``'link'``, dz_plant/loop_link.py, dz-run's realtime default).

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
import os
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


class _DdsPort:
    """One side of the DDS round trip: publish to ``out_topic``, take raw from ``in_topic``."""

    def __init__(self, name: str, out_topic: str, in_topic: str) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        self._rclpy, self.context, self.node, msg_type, qos = _node(name)
        self.pub = self.node.create_publisher(msg_type, out_topic, qos)
        self.sub = self.node.create_subscription(msg_type, in_topic, lambda _m: None, qos,
                                                 raw=True)
        self._waitset = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, self.context.handle)

    def send(self, data: bytes) -> None:
        self.pub.publish(data)

    def take(self) -> bytes | None:
        from dz_plant.ros.take import take
        taken = take(self.sub)
        return None if taken is None else taken[0]

    def wait(self, timeout_ns: int) -> None:
        from dz_plant.ros.take import wait_for_data
        wait_for_data(self.context, self._waitset, (self.sub,), timeout_ns)

    def matched(self) -> bool:
        return self.pub.get_subscription_count() >= 1 and self.sub.get_publisher_count() >= 1

    def close(self) -> None:
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


class _LinkPort:
    """One side of the round trip over the loop link's pipes (dz_plant/loop_link.py)."""

    def __init__(self, read_fd: int, write_fd: int) -> None:
        from dz_plant.loop_link import LoopLink
        self.link = LoopLink(read_fd, write_fd)
        self._queue: list[bytes] = []

    def send(self, data: bytes) -> None:
        self.link.send(data)

    def take(self) -> bytes | None:
        if not self._queue:
            self._queue = self.link.receive()
        return self._queue.pop(0) if self._queue else None

    def wait(self, timeout_ns: int) -> None:
        self.link.wait(timeout_ns)

    def matched(self) -> bool:
        return True

    def close(self) -> None:
        self.link.close()


def _echo(seconds: float, fds: tuple[int, int] | None) -> int:
    """The child: answer each ping with the same bytes, for ``seconds`` after the first."""
    from dz_plant.rt import apply_placement, freeze_heap
    port: Any = (_DdsPort('dz_bench_echo', 'dz_bench/pong', 'dz_bench/ping') if fds is None
                 else _LinkPort(*fds))
    freeze_heap()
    first = None
    placed = 0
    while first is None or time.monotonic() - first < seconds + 2.0:
        data = port.take()
        if data is None:
            port.wait(5_000_000)
            continue
        port.send(data)
        if first is None:
            first = time.monotonic()
        if placed < 3 and time.monotonic() - first > 0.5 * placed:
            # As the controller: placed after the peer matched, again as discovery adds threads.
            apply_placement([threading.get_native_id()], 85, 90, -1)
            placed += 1
    port.close()
    return 0


def platform_round_trip(seconds: float = 5.0, transport: str = 'dds') -> dict[str, Any]:
    """Run the bare round trip at 2 kHz for ``seconds`` and report it as the loop is reported.

    Both sides are child processes (``python -m dz_control.ros.round_trip``): the placement
    sets every thread of a process, so the caller's own threads must not be in one (a first
    version pinged from the calling thread, and left dz-bench's whole process under
    SCHED_FIFO on the loop's CPU for the runs after it).

    Args:
        seconds: Length of the measured loop (s).
        transport: ``'dds'`` (raw CDR through rclpy, the loop's transport with
            ``run.loop_link: false`` and between hosts) or ``'link'`` (the loop link's pipes,
            dz_plant/loop_link.py: dz-run's realtime default).

    Returns:
        ``on_time_ratio`` (ticks whose pong came back before the next tick), ``latency_p50_us``
        / ``latency_p99_us`` (ping publish to pong taken), ``jitter_p99_us`` (tick lateness),
        ``cpu_percent`` of the pinging process, ``placement`` (what the host refused, or
        ``'ok'``), or ``error`` when the echo never answered.
    """
    if transport not in ('dds', 'link'):
        raise ValueError(f"transport must be 'dds' or 'link', got {transport!r}")
    try:
        done = subprocess.run([sys.executable, '-m', _MODULE, 'ping', str(seconds), transport],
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


def _ping(seconds: float, transport: str) -> dict[str, Any]:
    """The pinging child: start the echo, match, warm the path, run the loop."""
    echo_args = [sys.executable, '-m', _MODULE, 'echo', str(seconds)]
    if transport == 'link':
        from dz_plant.loop_link import link_pipes
        mine, theirs = link_pipes()
        child = subprocess.Popen(echo_args + ['%d,%d' % theirs], pass_fds=theirs,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for fd in theirs:
            os.close(fd)
        port: Any = _LinkPort(*mine)
    else:
        child = subprocess.Popen(echo_args, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
        port = _DdsPort('dz_bench_ping', 'dz_bench/ping', 'dz_bench/pong')
    result: dict[str, Any] = {}
    try:
        deadline = time.monotonic() + 30.0
        while not port.matched():
            if time.monotonic() > deadline or child.poll() is not None:
                return {'error': 'the echo process never matched'}
            time.sleep(0.01)
        # Warm the path (discovery of the reverse direction) before counting.
        template = _template()
        seq = 0
        answered = False
        while not answered and time.monotonic() < deadline:
            seq += 1
            port.send(_ping_bytes(template, -seq))
            time.sleep(0.01)
            answered = port.take() is not None
        while port.take() is not None:
            pass
        if not answered:
            return {'error': 'the echo process never answered'}
        result = _ping_loop(port, template, seconds)
    finally:
        port.close()
        try:
            child.wait(timeout=seconds + 10.0)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
    return result


def _ping_loop(port: Any, template: bytes, seconds: float) -> dict[str, Any]:
    """The pinging loop, in this (child) process's main thread: placed as the plant's tick."""
    from dz_plant.rt import apply_placement, freeze_heap, wait_until
    notes = apply_placement([threading.get_native_id()], 80, 84, -1)
    freeze_heap()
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
            data = port.take()
            if data is not None:
                i = _seq(data)
                if 0 <= i < n:
                    back[i] = time.monotonic_ns()
                continue
            remaining = deadline - _MARGIN_NS - time.monotonic_ns()
            if remaining <= 0:
                break
            port.wait(remaining)
        late[k] = wait_until(deadline, _MARGIN_NS) - deadline
        if k:
            on_time[k - 1] = back[k - 1] >= 0
        sent[k] = time.monotonic_ns()
        port.send(_ping_bytes(template, k))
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
    """``python -m dz_control.ros.round_trip ping SECONDS [dds|link]`` or ``echo SECONDS
    [READ_FD,WRITE_FD]`` (the two child processes)."""
    role, seconds = argv[0], float(argv[1])
    if role == 'echo':
        fds = tuple(int(x) for x in argv[2].split(',')) if len(argv) > 2 else None
        return _echo(seconds, fds)  # type: ignore[arg-type]
    transport = argv[2] if len(argv) > 2 else 'dds'
    print(json.dumps(_ping(seconds, transport), allow_nan=False), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
