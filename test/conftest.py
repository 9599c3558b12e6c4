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
