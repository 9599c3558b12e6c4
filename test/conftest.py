"""Test-session isolation: a ROS_DOMAIN_ID no other session on this host holds, localhost only.

Set before rclpy is imported anywhere, so every node of the session (and every subprocess
started from it, which inherits the environment) stays on this session's private domain. The
id is claimed with an exclusive lock on ``/tmp/dz_servo-domain-<id>.lock`` held for the whole
session, so two test runs on one host never share a domain (a pid-derived id alone collides).
"""
from __future__ import annotations

import fcntl
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

_DOMAIN_LOCK: IO[str] | None = None


def _lock_free_domain(start: int) -> tuple[int, IO[str]]:
    """Lock a free domain id in 1..100 (the usable range below 101), searching from ``start``."""
    for i in range(100):
        domain = 1 + (start + i) % 100
        f = open(Path(tempfile.gettempdir()) / f'dz_servo-domain-{domain}.lock', 'w')
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        return domain, f
    raise RuntimeError('no free ROS_DOMAIN_ID in 1..100 on this host')


def _claim_domain_id() -> int:
    global _DOMAIN_LOCK
    domain, _DOMAIN_LOCK = _lock_free_domain(os.getpid() % 100)  # held until the process exits
    return domain


if 'DZ_SERVO_TEST_DOMAIN' not in os.environ:
    os.environ['DZ_SERVO_TEST_DOMAIN'] = os.environ['ROS_DOMAIN_ID'] = str(_claim_domain_id())
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')


@pytest.fixture
def context() -> Iterator[Any]:
    """A fresh rclpy context per test; nodes created with it are torn down at its shutdown."""
    import rclpy
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


#: The bare round trip's latency p50 (us) above which this host cannot run the 2 kHz loop:
#: twice the 63-77 us of the issue's prototype, measured on the host the realtime targets were
#: set on (the full loop held on-time 0.9996-0.9999 there). Session 8's host gave 198-292 us
#: (bare, on time), and the full loop's two processes took 95-98% of their CPU and faulted or
#: held 0.57-0.94 (docs/RELIABILITY.md).
SLOW_ROUND_TRIP_US = 150.0
_ROUND_TRIPS: list[dict[str, Any]] = []


def realtime_host_or_skip() -> dict[str, Any]:
    """Skip the calling test when this host cannot run the 2 kHz loop at all, as measured by
    the bare round trip between two processes (:mod:`dz_control.ros.round_trip`; the better
    of two 1 s runs, measured once per session). For tests whose subject needs the loop to
    hold (tracking, ownership judged by tracking); those of a loop that fails (faults, hold or
    fault under a hog) run everywhere. The skip names the figures, so it shows in ``-ra``.

    ``DZ_SERVO_FORCE_REALTIME=1`` runs them anyway (to see how a slow host fails them).

    Returns:
        The round trip's figures (the better run) when the host can run the loop (empty when
        forced).
    """
    if os.environ.get('DZ_SERVO_FORCE_REALTIME') == '1':
        return {}
    if not _ROUND_TRIPS:
        from dz_control.ros.round_trip import platform_round_trip
        trips = [platform_round_trip(1.0) for _ in range(2)]
        ok = [t for t in trips if 'error' not in t]
        _ROUND_TRIPS.append(min(ok, key=lambda t: t['latency_p50_us']) if ok else trips[0])
    best = _ROUND_TRIPS[0]
    if 'error' in best:
        pytest.skip(f'bare round trip failed on this host: {best["error"]}')
    if best['latency_p50_us'] > SLOW_ROUND_TRIP_US or best['on_time_ratio'] < 0.99:
        pytest.skip(f'this host cannot run the 2 kHz loop: bare round trip latency p50 '
                    f'{best["latency_p50_us"]:.0f} us (> {SLOW_ROUND_TRIP_US:.0f}), on-time '
                    f'{best["on_time_ratio"]:.4f}, {best["cpu_percent"]:.0f}% CPU for one side')
    return best


def spin_until(executor: Any, predicate: Callable[[], bool], timeout_s: float) -> bool:
    """Spin ``executor`` until ``predicate()`` holds or ``timeout_s`` (wall) passes."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.005)
    return True


def pytest_sessionstart(session: Any) -> None:
    """Compile (or load) the kernels once before any test, so that no test's timeout (a node
    process that must come up within seconds) pays a fresh install's compile."""
    from dz_control.warmup import warm_up
    seconds = warm_up()
    if seconds > 5.0:
        print(f'\ndz_servo: kernels compiled in {seconds:.0f} s (cached from now on)')


def pytest_collection_modifyitems(config: Any, items: list[Any]) -> None:
    """Tests marked ``realtime`` judge a shared VM's wall clock, which stalls for tens of ms
    at times (see dz-bench's platform baseline): one rerun absorbs a host stall; failing twice
    is a failure."""
    for item in items:
        if item.get_closest_marker('realtime') is not None:
            item.add_marker(pytest.mark.flaky(reruns=1, reruns_delay=1))


_NEXT_DOMAIN = [0]


@pytest.fixture(autouse=True)
def _private_domain() -> Iterator[int]:
    """Each test on a domain of its own, taken round-robin, so the nodes and processes of one
    test never meet another's (a process of a failed test that outlives it for a few seconds
    once answered the next test's plant). The session's own id stays locked too."""
    start = int(os.environ['DZ_SERVO_TEST_DOMAIN']) + _NEXT_DOMAIN[0]
    domain, lock = _lock_free_domain(start)
    _NEXT_DOMAIN[0] = (domain - int(os.environ['DZ_SERVO_TEST_DOMAIN'])) % 100
    previous = os.environ['ROS_DOMAIN_ID']
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    try:
        yield domain
    finally:
        os.environ['ROS_DOMAIN_ID'] = previous
        lock.close()
