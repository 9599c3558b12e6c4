"""Fixtures and helpers for launch-free integration tests: ``context`` and ``spin_until`` live
in ``test/conftest.py`` (shared with the unit tests that start nodes)."""
from __future__ import annotations

import signal
import subprocess
from typing import Any

from dz_control.scenario import load_scenario

from ..conftest import realtime_host_or_skip, spin_until

__all__ = ['realtime_host_or_skip', 'spin_until', 'stop_with_sigint', 'unplaced_realtime']


def stop_with_sigint(proc: subprocess.Popen) -> tuple[int, str]:
    """SIGINT ``proc`` (if running), wait 15 s (then kill); its exit code and stderr."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return proc.returncode, err


def unplaced_realtime(duration_s: float = 2.0, **run: Any) -> dict[str, dict[str, Any]]:
    """The PMSM scenario in realtime, unplaced (no FIFO, no pinning, CPU not kept awake: a
    test host may refuse them) for ``duration_s``, with ``run`` options (e.g. ``loop_link``).

    The following-error limit is wide: these tests are about what the run records and
    reports, and an unplaced loop on a slow host may trip the shipped one (the run would end
    early, its bag still consistent)."""
    sections = load_scenario('pmsm')
    sections['plant'].update(clock_mode='realtime', realtime_priority=0, cpu=-2,
                             keep_awake=False, duration_s=duration_s)
    sections['controller'].update(realtime_priority=0, cpu=-2, following_error_limit=10.0)
    sections['run'].update(duration_s=duration_s, **run)
    return sections
