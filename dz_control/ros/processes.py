"""The realtime half of dz-run's composition: plant and controller as processes, the start of
a realtime run at sample 0, and what is measured of the processes (CPU, memory, wall time).

A realtime run is two processes (one interpreter's GIL shared by the 2 kHz tick thread and the
controller made ticks late: 1,564 of 2,000 ticks/s in one process, measured), placed by
themselves on one CPU (:mod:`dz_plant.rt`); dz-run and its recorder keep the other CPUs.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml
from rclpy.node import Node
from std_srvs.srv import Trigger

from dz_control.errors import RunError
from dz_control.procfs import cpu_seconds, rss_mb
from dz_control.realtime import SATURATED_CPU_PERCENT, loop_cpu_percent
from dz_control.ros.record_node import Recorder
from dz_control.ros.spinner import DirectSpinner
from dz_control.scenario import run_flag
from dz_plant.errors import EXIT_FAULT, DriveFault
from dz_plant.loop_link import link_pipes

__all__ = ['ProcessLoop', 'cpu_now', 'int_or', 'reset_when_streaming', 'rss_now', 'run_wall_s',
           'stop_processes', 'use_loop_link', 'write_params_file']


def write_params_file(path: Path, sections: dict[str, dict[str, Any]],
                      namespace: str = '') -> None:
    """Write the ``plant`` and ``controller`` sections as a ROS 2 parameter file, for nodes in
    ``namespace`` (``/axis1/plant:``; a bare ``plant:`` applies to ``/plant`` only)."""
    prefix = f'/{namespace.strip("/")}/' if namespace.strip('/') else ''
    data = {prefix + node: {'ros__parameters': dict(values)}
            for node, values in sections.items() if node in ('plant', 'controller')}
    path.write_text(yaml.safe_dump(data, sort_keys=False))


def stop_processes(procs: Iterable[subprocess.Popen[Any]], timeout_s: float) -> None:
    """SIGINT every process still running, wait ``timeout_s`` for each, kill the ones hung."""
    procs = list(procs)
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for proc in procs:
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


class ProcessLoop:
    """Plant and controller as two processes (``python -m`` of their executables).

    The controller starts first; :meth:`start_plant` starts the plant once the controller is
    on the graph, so that a plant streaming from its start is answered from its first states
    (a controller that joined late would see the reference far from the state and trip its
    following-error limit).
    """

    def __init__(self, sections: dict[str, dict[str, Any]], workdir: Path,
                 namespace: str = '', link: bool = False) -> None:
        self._params = workdir / 'run_params.yaml'
        # The loop link (dz_plant/loop_link.py): each process inherits its two pipe ends,
        # named in its parameters; this process closes its copies once each has started.
        self._fds: dict[str, tuple[int, ...]] = {'plant': (), 'controller': ()}
        if link:
            plant_fds, controller_fds = link_pipes()
            self._fds = {'plant': plant_fds, 'controller': controller_fds}
            sections = {**sections,
                        'plant': {**sections['plant'], 'loop_link': '%d,%d' % plant_fds},
                        'controller': {**sections['controller'],
                                       'loop_link': '%d,%d' % controller_fds}}
        write_params_file(self._params, sections, namespace)
        ns = namespace.strip('/')
        # In the axis's namespace, with its clock (dz_control.ros.axes).
        self._axis_args = (['-r', f'__ns:=/{ns}', '-r', f'/clock:=/{ns}/clock'] if ns else [])
        self._logs = {name: open(workdir / f'{name}.log', 'w+') for name in ('plant', 'controller')}
        self.procs: dict[str, subprocess.Popen[Any]] = {}
        self._start('controller', 'dz_control.ros.controller_node')

    def _start(self, name: str, module: str) -> None:
        try:
            self.procs[name] = subprocess.Popen(
                [sys.executable, '-m', module, '--ros-args', *self._axis_args,
                 '--params-file', str(self._params)],
                stdout=self._logs[name], stderr=subprocess.STDOUT, pass_fds=self._fds[name])
        finally:
            self._close_fds(name)

    def _close_fds(self, name: str) -> None:
        for fd in self._fds[name]:
            try:
                os.close(fd)
            except OSError:
                pass
        self._fds[name] = ()

    def start_plant(self, node: Node, spin: Callable[[Callable[[], bool]], None],
                    timeout_s: float) -> None:
        """Start the plant once the controller publishes ``controller/analysis``.

        Raises:
            RunError: the controller did not come up within ``timeout_s`` or exited.
        """
        deadline = time.monotonic() + timeout_s

        def up() -> bool:
            proc = self.procs['controller']
            if proc.poll() is not None:
                raise RunError(f'controller exited with code {proc.returncode}: '
                               f'{self.log_tail("controller")}')
            if time.monotonic() > deadline:
                raise RunError(f'the controller did not come up within {timeout_s} s')
            return node.count_publishers('controller/analysis') > 0

        spin(up)
        self._start('plant', 'dz_plant.ros.plant_node')

    def log_tail(self, name: str, lines: int = 5) -> str:
        f = self._logs[name]
        f.flush()
        f.seek(0)
        return ' | '.join(f.read().strip().splitlines()[-lines:])

    def close(self) -> None:
        for name in self._fds:
            self._close_fds(name)   # the plant's ends, when it never started
        stop_processes(self.procs.values(), timeout_s=5.0)
        for f in self._logs.values():
            f.close()


def use_loop_link(run: Mapping[str, Any]) -> bool:
    """Whether a realtime run's plant and controller talk over the loop link
    (dz_plant/loop_link.py): ``run.loop_link``, default true; false: through DDS.

    Raises:
        ParameterError: ``loop_link`` is not a boolean.
    """
    return run_flag(run, 'loop_link', True)


def int_or(text: str | None, default: int) -> int:
    try:
        return int(text) if text is not None else default
    except ValueError:
        return default


def cpu_now(loop: ProcessLoop | None) -> dict[str, float | None]:
    """CPU seconds so far of each child process and of this one (``run``: dz-run, recorder)."""
    out: dict[str, float | None] = {'run': cpu_seconds(os.getpid())}
    if loop is not None:
        for name, proc in loop.procs.items():
            out[name] = cpu_seconds(proc.pid) if proc.poll() is None else None
    return out


def rss_now(loop: ProcessLoop | None) -> dict[str, float]:
    """Resident memory (MB) of each running child process."""
    if loop is None:
        return {}
    return {name: rss_mb(proc.pid) for name, proc in loop.procs.items() if proc.poll() is None}


def run_wall_s(diagnostics: dict[str, str], fallback: float) -> float:
    """The run's own wall time: the plant's ticks over its measured rate (first to last tick),
    not dz-run's start-up and drain."""
    try:
        ticks, rate = int(diagnostics['ticks']), float(diagnostics['rate_hz'])
    except (KeyError, ValueError):
        return fallback
    return (ticks - 1) / rate if ticks > 1 and rate > 0 else fallback


#: Realtime: stream this long before the reset that makes sample 0, so the placement of both
#: processes (applied at 0.5 s intervals after they matched, dz_plant/rt.py) is complete.
_SETTLE_S = 2.0


def reset_when_streaming(collector: Node, spinner: DirectSpinner, loop: ProcessLoop,
                          recorder: Recorder | None, epoch: dict[str, Any],
                          timeout_s: float) -> None:
    """Realtime: once the controller answers the streaming plant (analysis arrives) for
    :data:`_SETTLE_S` and the recorder sees every periodic topic, call ``plant/reset``: that
    is the run's sample 0, in the bag (``record_from_reset``) and in the summary.

    Raises:
        RunError: not connected, or the reset not answered, within ``timeout_s``.
    """
    client = collector.create_client(Trigger, 'plant/reset')
    deadline = time.monotonic() + timeout_s
    first: list[float] = []

    def connected() -> bool:
        for name, proc in loop.procs.items():
            if proc.poll() == EXIT_FAULT:
                raise DriveFault(f'{name} faulted before the run started (while streaming): '
                                 f'{loop.log_tail(name, 2)}')
            if proc.poll() is not None:
                raise RunError(f'{name} exited with code {proc.returncode} before the run '
                               f'started: {loop.log_tail(name)}')
        if time.monotonic() > deadline:
            raise RunError(f'the realtime loop did not connect within {timeout_s} s '
                           '(no controller/analysis, or the recorder saw no traffic)')
        if epoch['seen'] and not first:
            first.append(time.monotonic())
        return (bool(first) and time.monotonic() - first[0] >= _SETTLE_S
                and client.service_is_ready()
                and (recorder is None or recorder.saw_traffic()))

    spinner.spin_until(connected)
    epoch['reset'] = True
    cpu0, wall0 = cpu_now(loop), time.monotonic()
    future = client.call_async(Trigger.Request())
    spinner.spin_until(lambda: future.done() or time.monotonic() > deadline)
    if not future.done() or not future.result().success:
        raise RunError('plant/reset was not answered: the run could not start at sample 0'
                       + _saturation_note(cpu0, cpu_now(loop), time.monotonic() - wall0))


def _saturation_note(before: dict[str, float | None], after: dict[str, float | None],
                     wall_s: float) -> str:
    """Why a reset may go unanswered: the loop filled its CPU, and the plant's executor (normal
    scheduling, on that CPU, below the FIFO threads) got no time to serve it (seen on session
    8's host, where plant + controller took 95-98% of their CPU). Empty when it did not."""
    if wall_s <= 0:
        return ''
    share = loop_cpu_percent({n: None if after.get(n) is None or before.get(n) is None
                              else 100.0 * (after[n] - before[n]) / wall_s  # type: ignore
                              for n in ('plant', 'controller')})
    if share is None or share < SATURATED_CPU_PERCENT:
        return ''
    return (f' (plant + controller used {share:.0f}% of a CPU meanwhile: the loop fills the '
            "CPU they share, so the plant's executor could not serve the reset; this host does "
            'not give the loop enough CPU, see docs/RELIABILITY.md)')


