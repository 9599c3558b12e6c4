"""Real-time placement for the 2 kHz executables: CPU affinity, ``SCHED_FIFO`` per thread, and
keeping the CPU out of deep idle.

The measured design (issue "Realtime that closes the loop"; figures in docs/RELIABILITY.md):
plant and controller run **on the same CPU**, every thread of both under ``SCHED_FIFO``, and the
DDS threads of each process above its loop thread:

========================  ========  ==========================================================
thread                    priority  why
========================  ========  ==========================================================
controller DDS threads    90        a state is handed to the controller the moment it lands
controller loop           85        it computes and publishes the command before the plant
                                    runs on
plant DDS threads         84        the command reaches the plant's queue before the plant
                                    resumes
plant tick                80        lowest FIFO: it is the one that waits
executors, ``dds.ev.*``,  normal    housekeeping (timers, services, diagnostics) and Fast
``dds.asyn.*``                      DDS's event and asynchronous-send threads (reliable
                                    heartbeats, acks, resends) run only when the loop leaves
                                    the CPU idle
========================  ========  ==========================================================

Why the background class: at FIFO 84-90 the event threads woke 12 times a tick between them
(16,000 and 8,000 wake-ups/s in the controller and the plant, each preempting a loop thread),
and a housekeeping turn in the controller's loop thread (0.5 ms every 50 ms) or a diagnostics
publish in the plant's executor (1 Hz) held the shared CPU while the tick waited: 421-5,641
ticks of 30,000 were more than a period late, in bursts 50 ms apart (measured, 15 s runs).
With the event thread alone moved down, the plant's ``dds.asyn`` thread at FIFO 84 twice took
70% of the CPU for seconds and starved the executor: ``plant/reset`` went unanswered.

The whole round trip then runs inside the plant's ``publish()`` call, with no hand-off between
CPUs (across CPUs a blocking wake-up cost about 60 us at p50 and 250 us at p99 per message,
measured). FIFO on the loop threads alone starved Fast DDS's own receive threads
(``dds.shm.*``) and scored an on-time ratio of 0.105, so :func:`apply_placement` walks
``/proc/self/task`` and sets every thread. The rest of the host (the recorder, dz-run) keeps the
other CPU(s).

The latency tail came from the virtual CPU going idle between ticks (sleep overshoot p50/p99
50/168 us idle against 23/70 us kept awake). :class:`KeepAwake` holds ``/dev/cpu_dma_latency``
at 0 us as cyclictest does: the haltpoll and menu cpuidle governors then choose the polling
state, so a wake-up costs no VM exit. It is released when the process ends.

Everything here needs root or ``CAP_SYS_NICE``; when the host refuses, each call says why and
the process runs on unchanged (the nodes log it and put it in their diagnostics).
"""
from __future__ import annotations

import gc
import os
import struct
import sys
import time
from collections.abc import Iterable
from typing import BinaryIO

__all__ = ['BACKGROUND_THREADS', 'LOOP_SWITCH_INTERVAL_S', 'KeepAwake', 'apply_placement',
           'freeze_heap', 'last_cpu', 'pin_threads', 'prompt_gil_handoff', 'release_gil_handoff',
           'set_realtime_priority', 'thread_ids', 'thread_name', 'wait_until']


def wait_until(deadline_ns: int, margin_ns: int) -> int:
    """The 2 kHz loops' wait: sleep to ``margin_ns`` before ``deadline_ns`` (monotonic ns),
    then yield the CPU (and the GIL) until it; sleep overshoot is the latency tail (p99 70-168
    us measured), the spin absorbs it.

    Returns:
        ``time.monotonic_ns()`` when the deadline was reached (at or after it).
    """
    now = time.monotonic_ns()
    if deadline_ns - now > margin_ns:
        time.sleep((deadline_ns - now - margin_ns) / 1e9)
    while (now := time.monotonic_ns()) < deadline_ns:
        # Yields the CPU and the GIL (for the executor thread). Not time.sleep(0): that is a
        # clock_nanosleep arming a timer, 2-4 times dearer a pass in a nested guest (a 2 kHz
        # SCHED_FIFO loop, margin 20 us: 13.4 against 19.9 us of CPU a tick, 2026-12-17).
        os.sched_yield()
    return now


def thread_ids() -> list[int]:
    """The kernel thread ids of this process (``/proc/self/task``); ``[0]`` when unreadable."""
    try:
        return sorted(int(t) for t in os.listdir('/proc/self/task'))
    except OSError:
        return [0]


def last_cpu() -> int:
    """The highest CPU this process may run on (the default real-time CPU)."""
    try:
        return max(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return 0


def _set_fifo(tids: Iterable[int], priority: int) -> str | None:
    if not hasattr(os, 'sched_setscheduler'):
        return 'this platform has no sched_setscheduler'
    param = os.sched_param(max(1, min(int(priority), os.sched_get_priority_max(os.SCHED_FIFO))))
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
        except ProcessLookupError:
            continue  # the thread ended meanwhile
        except PermissionError:
            return 'SCHED_FIFO not permitted (needs root, CAP_SYS_NICE or an rtprio limit)'
        except OSError as err:  # e.g. EINVAL: an RT group without runtime (cgroup v1)
            return f'SCHED_FIFO refused: {err}'
    return None


def set_realtime_priority(priority: int) -> str | None:
    """Put all threads of this process under ``SCHED_FIFO`` at ``priority`` (1..99).

    Returns:
        ``None`` on success, else the reason it was not applied.
    """
    if priority <= 0:
        return 'realtime_priority is 0: normal scheduling'
    return _set_fifo(thread_ids(), priority)


def pin_threads(cpus: set[int], tids: Iterable[int] | None = None) -> str | None:
    """Restrict threads (default: every thread of this process) to ``cpus``.

    ``sched_setaffinity(0)`` moves only the calling thread, so each thread is set by its id.

    Returns:
        ``None`` on success, else why not.
    """
    if not hasattr(os, 'sched_setaffinity'):
        return 'this platform has no sched_setaffinity'
    for tid in (thread_ids() if tids is None else tids):
        try:
            os.sched_setaffinity(tid, cpus)
        except ProcessLookupError:
            continue
        except (PermissionError, OSError) as err:
            return f'CPU affinity {sorted(cpus)} refused: {err}'
    return None


#: Thread-name prefixes of the background class (Fast DDS's timed-event thread).
BACKGROUND_THREADS = ('dds.ev', 'dds.asyn')


def thread_name(tid: int) -> str:
    """The kernel name (``comm``) of thread ``tid`` of this process; ``''`` when gone."""
    try:
        with open(f'/proc/self/task/{tid}/comm', encoding='utf-8', errors='replace') as f:
            return f.read().strip()
    except OSError:
        return ''


def _set_normal(tids: Iterable[int]) -> None:
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            continue  # gone, or not permitted: it keeps what it had (normal unless we set it)


def apply_placement(loop_tids: Iterable[int], loop_priority: int, dds_priority: int,
                    cpu: int, background_tids: Iterable[int] = ()) -> list[str]:
    """Place this process for the real-time loop (see the module docstring).

    Args:
        loop_tids: Kernel ids of the loop thread(s) (``threading.get_native_id()``); they get
            ``loop_priority``.
        loop_priority: ``SCHED_FIFO`` priority of the loop threads (0 = leave all threads at
            normal scheduling).
        dds_priority: ``SCHED_FIFO`` priority of the DDS receive threads and any other thread
            not named here (0 = normal scheduling).
        cpu: The CPU for every thread; ``-1`` = the last CPU, ``-2`` = no pinning.
        background_tids: Threads that keep normal scheduling (the executor's); Fast DDS's
            event threads (:data:`BACKGROUND_THREADS`) join them.

    Returns:
        What was refused, one sentence each (empty when everything applied).
    """
    loop = set(loop_tids)
    notes = []
    if cpu != -2:
        target = last_cpu() if cpu == -1 else int(cpu)
        why = pin_threads({target})
        if why:
            notes.append(why)
    tids = [t for t in thread_ids() if t not in loop]
    background = set(background_tids) | {t for t in tids
                                         if thread_name(t).startswith(BACKGROUND_THREADS)}
    others = [t for t in tids if t not in background]
    for group, prio in ((others, dds_priority), (sorted(loop), loop_priority)):
        if prio > 0 and loop_priority > 0:
            why = _set_fifo(group, prio)
            if why and why not in notes:
                notes.append(why)
    _set_normal(sorted(background))
    return notes


class KeepAwake:
    """Hold ``/dev/cpu_dma_latency`` at 0 us for this object's life (the PM QoS interface).

    While the file stays open with 0 written to it, cpuidle governors pick the polling idle
    state on every CPU: a sleeping tick thread wakes without the idle exit (see the module
    docstring for the figures). The request ends when :meth:`close` is called or the process
    exits, so nothing about the host is changed for good.

    Attributes:
        refused: Why it is not held (``None`` when held).
        ineffective: Why, held, it changes nothing on this host (``None`` when it works): only
            a cpuidle governor reads the request, and a guest without a cpuidle driver
            (``current_driver`` = ``none``, seen in session 8) idles with ``HLT`` regardless.
    """

    PATH = '/dev/cpu_dma_latency'
    DRIVER = '/sys/devices/system/cpu/cpuidle/current_driver'

    def __init__(self) -> None:
        self._file: BinaryIO | None = None
        self.refused: str | None = None
        self.ineffective: str | None = None
        try:
            with open(self.DRIVER, encoding='utf-8') as f:
                if f.read().strip() == 'none':
                    self.ineffective = ('no cpuidle driver: the CPU idles with HLT whatever '
                                        f'{self.PATH} asks')
        except OSError:
            pass  # no cpuidle in sysfs at all: nothing to say either way
        try:
            f = open(self.PATH, 'wb', buffering=0)  # noqa: SIM115 - held for the object's life
            f.write(struct.pack('i', 0))
        except OSError as err:
            self.refused = f'cannot hold {self.PATH} at 0: {err.strerror or err}'
            return
        self._file = f

    @property
    def held(self) -> bool:
        """Whether the 0 us request is in force."""
        return self._file is not None

    def close(self) -> None:
        """Release the request."""
        if self._file is not None:
            self._file.close()
            self._file = None


def freeze_heap() -> None:
    """Move every object allocated so far (modules, kernels, the node) out of the cyclic
    garbage collector's reach (``gc.freeze``), so that a full collection in the 2 kHz loop
    walks only what the loop itself allocates: with rclpy, numba and numpy loaded, a
    generation-2 collection of the whole heap takes milliseconds, and a loop thread under
    SCHED_FIFO holds the shared CPU for all of it."""
    gc.collect()
    gc.freeze()
    prompt_gil_handoff()


#: The interpreter's switch interval while a 2 kHz loop thread shares its process (s). A thread
#: waiting for the GIL asks the holder to drop it only after one switch interval (5 ms by
#: default): the tick thread waited that long behind the executor thread. With the executor at
#: normal scheduling below the loop, 20 us bounds that wait.
LOOP_SWITCH_INTERVAL_S = 2e-5
_PROMPT_HOLDERS: list[float] = []   # the switch interval before the first holder, per holder


def prompt_gil_handoff() -> None:
    """Set the interpreter's switch interval to :data:`LOOP_SWITCH_INTERVAL_S` for a loop
    thread that must get the GIL within microseconds; :func:`release_gil_handoff` undoes it
    once the last caller is done (calls nest: two plants in one process keep it until both
    stopped).

    Not only for the executables: a realtime plant composed in a Python process (a test, the
    API) kept the default 5 ms and its tick thread starved behind the executor's thread. The
    realtime identification sweep, plant and identify node in one process, measured
    2026-12-17, three runs each: default interval, 1,052-2,357 ticks stepped over (stalls over
    20 ms), answers up to 24 ms late, and 2 of 3 sweeps refused as non-monotonic; 20 us, no
    tick stepped over, answers at most 5.5-13 ms late, 3 of 3 fits.
    """
    _PROMPT_HOLDERS.append(sys.getswitchinterval())
    sys.setswitchinterval(LOOP_SWITCH_INTERVAL_S)


def release_gil_handoff() -> None:
    """Undo one :func:`prompt_gil_handoff`; the last one restores the interval from before the
    first. A release without a matching call does nothing."""
    if _PROMPT_HOLDERS:
        before = _PROMPT_HOLDERS.pop()
        if not _PROMPT_HOLDERS:
            sys.setswitchinterval(before)
