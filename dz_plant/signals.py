"""SIGINT and SIGTERM as exceptions that unwind through ``finally``, for every executable.

Why a module of its own: the same two rules hold in the node executables and in ``dz-run``.

* **Always installed.** A process started in the background by a non-interactive shell
  (``dz-run pmsm & ... kill -INT $!``) inherits SIGINT *ignored*, and Python then leaves it
  ignored: that is why SIGINT to ``dz-run`` used to be lost and the run went on to its end.
  :func:`install_stop_handlers` installs the handlers whatever was inherited, as rclcpp's
  signal handler does, so an explicit ``kill -INT`` always stops the job.
* **Exceptions, not rclpy's handler.** rclpy's handler shuts the context down from the signal,
  and the next wait on it raised ``RCLError`` (the traceback of ``dz-controller`` on Ctrl-C).
  Here SIGINT and SIGTERM raise :class:`StopSignal` (a :class:`KeyboardInterrupt`, so no
  ``except Exception`` swallows it) in the main thread; the executable's ``finally`` closes
  bags and removes temporary folders with a context that is still valid, then exits 130
  (SIGINT) or 143 (SIGTERM). Initialise rclpy with ``SignalHandlerOptions.NO``.

While an executable tears down, :func:`signals_deferred` keeps a second signal from cutting the
teardown short (a bag half closed): it is remembered, not raised.
"""
from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType

from dz_plant.errors import EXIT_INTERRUPTED, EXIT_TERMINATED, DzServoError, Terminated

__all__ = ['Interrupted', 'StopSignal', 'as_error', 'atomic', 'defer_signals',
           'install_stop_handlers', 'signals_deferred', 'stop_code', 'stop_error',
           'wake_on_signals']


class Interrupted(DzServoError):
    """SIGINT (Ctrl-C) arrived: the job stopped cleanly (outputs closed, temporary files
    removed); exit code 130. :class:`~dz_plant.errors.Terminated` is its SIGTERM twin (143)."""

    exit_code = EXIT_INTERRUPTED
    label = 'interrupted'


class StopSignal(KeyboardInterrupt):
    """SIGINT or SIGTERM, raised in the main thread by :func:`install_stop_handlers`.

    Attributes:
        signum: ``signal.SIGINT`` or ``signal.SIGTERM``.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


#: Signals that arrived while :func:`signals_deferred` was active (first one first).
_pending: list[int] = []
_deferring = [0]


def _handler(signum: int, frame: FrameType | None) -> None:
    if _deferring[0]:
        _pending.append(signum)
        return
    raise StopSignal(signum)


def install_stop_handlers() -> None:
    """SIGINT and SIGTERM raise :class:`StopSignal` in the main thread from now on, even when
    the process inherited either signal ignored. From another thread (a library call, e.g. a
    replay in a test's worker thread) it does nothing: only the main thread may install."""
    if threading.current_thread() is not threading.main_thread():
        return
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, _handler)


@contextmanager
def signals_deferred() -> Iterator[list[int]]:
    """Within the block, SIGINT and SIGTERM are recorded (in the yielded list), not raised:
    a teardown runs to its end. Nested blocks are fine."""
    _deferring[0] += 1
    try:
        yield _pending
    finally:
        _deferring[0] -= 1


@contextmanager
def wake_on_signals(wake: Callable[[], None]) -> Iterator[None]:
    """Within the block, a SIGINT or SIGTERM also calls ``wake()`` (e.g. an executor's
    ``wake``), so that a main thread blocked in a C wait returns and raises
    :class:`StopSignal` at once rather than at the end of its wait.

    Why: Python runs a signal's handler only once the main thread is back in Python, so a
    main thread in ``spin_once(timeout_sec=T)`` answered a signal up to ``T`` late, and the
    realtime plant's 0.1 s turns for that (each empty turn Python holding the GIL, at normal
    priority) made its 2 kHz tick over 100 us late ten times a second (session 14,
    dz_plant/ros/plant_node.py's ``main``).
    How: the interpreter writes each signal's number to a pipe (``signal.set_wakeup_fd``),
    and a thread blocked on its read end calls ``wake()``. Only the main thread may set the
    wakeup fd: from another thread this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    previous = signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)

    def relay() -> None:
        while True:
            try:
                data = os.read(read_fd, 64)
            except OSError:
                return
            if not data:
                return   # the write end closed: the block is over
            try:
                wake()
            except Exception:  # noqa: BLE001 - an executor already shut down: nothing to wake
                return

    thread = threading.Thread(target=relay, name='signal-wake', daemon=True)
    thread.start()
    try:
        yield
    finally:
        signal.set_wakeup_fd(previous)
        os.close(write_fd)
        thread.join(timeout=1.0)
        os.close(read_fd)


class atomic:  # noqa: N801 - used like a function: ``with atomic():``
    """A section a stop must not cut in two (a record half written to a bag): a SIGINT or
    SIGTERM that arrives inside it is raised when it ends, not in the middle. Only the main
    thread receives signals; in another thread it does nothing. Cheap enough per message
    (~0.3 us)."""

    __slots__ = ('_mark', '_main')

    def __enter__(self) -> None:
        self._main = threading.get_ident() == _MAIN
        if self._main:
            self._mark = len(_pending)
            _deferring[0] += 1

    def __exit__(self, *exc: object) -> None:
        if self._main:
            _deferring[0] -= 1
            if not _deferring[0] and len(_pending) > self._mark:
                raise StopSignal(_pending.pop(self._mark))


_MAIN = threading.main_thread().ident


def defer_signals() -> list[int]:
    """From now on SIGINT and SIGTERM are only recorded (in the returned list): for the
    teardown at the end of an executable, which must not be cut short."""
    install_stop_handlers()
    _deferring[0] += 1
    return _pending


def stop_error(err: BaseException) -> DzServoError:
    """The :class:`~dz_plant.errors.DzServoError` for a stop: :class:`Interrupted` (130) for
    SIGINT or a plain KeyboardInterrupt, :class:`~dz_plant.errors.Terminated` (143) for
    SIGTERM."""
    if isinstance(err, StopSignal) and err.signum == signal.SIGTERM:
        return Terminated('SIGTERM: stopped')
    return Interrupted('SIGINT: stopped')


def as_error(err: BaseException) -> BaseException:
    """``err`` itself, or its :func:`stop_error` when it is a stop (for ``report_error``)."""
    return stop_error(err) if isinstance(err, KeyboardInterrupt) else err


def stop_code(err: BaseException) -> int:
    """130 for SIGINT / KeyboardInterrupt, 143 for SIGTERM."""
    return EXIT_TERMINATED if (isinstance(err, StopSignal)
                               and err.signum == signal.SIGTERM) else EXIT_INTERRUPTED
