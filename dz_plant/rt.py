"""Real-time scheduling for the 2 kHz executables (Linux ``SCHED_FIFO``).

On a loaded host the default scheduler wakes a sleeping tick thread milliseconds late (measured
here with two other CPU-bound processes: tick lateness p99 18 ms, command latency p50 4 ms).
A servo loop is normally run with a real-time priority; :func:`set_realtime_priority` gives
every thread of this process (the tick thread, the executor and the DDS threads, which already
exist after ``rclpy.init``) ``SCHED_FIFO`` at the given priority; threads created later inherit
it. Our loops sleep or block between samples, so a FIFO thread never holds a core for long.

Needs root or ``CAP_SYS_NICE`` (or an rtprio limit); without it the call reports why and the
node runs at normal priority.
"""
from __future__ import annotations

import os

__all__ = ['set_realtime_priority']


def set_realtime_priority(priority: int) -> str | None:
    """Put all threads of this process under ``SCHED_FIFO`` at ``priority`` (1..99).

    Returns:
        ``None`` on success, else the reason it was not applied (the process is unchanged).
    """
    if priority <= 0:
        return 'realtime_priority is 0: normal scheduling'
    if not hasattr(os, 'sched_setscheduler'):
        return 'this platform has no sched_setscheduler'
    param = os.sched_param(min(int(priority), os.sched_get_priority_max(os.SCHED_FIFO)))
    try:
        tids = [int(t) for t in os.listdir('/proc/self/task')]
    except OSError:
        tids = [0]
    try:
        for tid in tids:
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, param)
            except ProcessLookupError:
                continue  # the thread ended meanwhile
    except PermissionError:
        return 'SCHED_FIFO not permitted (needs root, CAP_SYS_NICE or an rtprio limit)'
    return None
