"""A stop signal inside an atomic section (a bag write) is raised when the section ends, not
in its middle (dz_plant.signals.atomic); a signal wakes a main thread blocked in a long
executor turn (dz_plant.signals.wake_on_signals)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from dz_plant.signals import StopSignal, atomic, install_stop_handlers, signals_deferred


@pytest.fixture
def handlers():
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    install_stop_handlers()
    yield
    for s, h in old.items():
        signal.signal(s, h)


def test_a_signal_inside_the_section_comes_after_it(handlers):
    done = []
    with pytest.raises(StopSignal) as err:
        with atomic():
            os.kill(os.getpid(), signal.SIGTERM)
            done.append('second half')  # not cut off
    assert done == ['second half'] and err.value.signum == signal.SIGTERM


def test_inside_a_teardown_it_stays_deferred(handlers):
    with signals_deferred() as pending:
        with atomic():
            os.kill(os.getpid(), signal.SIGINT)
        assert pending[-1] == signal.SIGINT  # remembered for the teardown, not raised
    pending.clear()


def test_without_a_signal_nothing_happens(handlers):
    with atomic():
        x = 1
    assert x == 1


def test_a_signal_wakes_a_main_thread_blocked_in_a_long_executor_turn():
    """spin_until in 30 s turns (a node with nothing to do) still stops within 5 s of a SIGINT
    or SIGTERM (dz_plant.signals.wake_on_signals; 0.15-0.17 s measured for the plant);
    without the wake the signal would wait for the turn to end."""
    code = textwrap.dedent('''
        import sys, rclpy
        from rclpy.executors import SingleThreadedExecutor
        from dz_plant.ros.executable import init_ros, spin_until
        from dz_plant.signals import StopSignal
        init_ros(None)
        ex = SingleThreadedExecutor()
        ex.add_node(rclpy.create_node('idle'))
        print('spinning', flush=True)
        try:
            spin_until(ex, lambda: False, turn_s=30.0)
        except StopSignal as err:
            print('stopped', err.signum, flush=True)
    ''')
    for sig in (signal.SIGINT, signal.SIGTERM):
        proc = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        try:
            assert proc.stdout.readline().strip() == 'spinning', proc.stderr.read()
            time.sleep(0.5)   # well inside the first 30 s turn
            sent = time.monotonic()
            proc.send_signal(sig)
            out, err = proc.communicate(timeout=20)
            took = time.monotonic() - sent
        finally:
            proc.kill()
        assert out.strip() == f'stopped {int(sig)}', err
        assert took < 5.0, took   # the turn would have run 29.5 s more
