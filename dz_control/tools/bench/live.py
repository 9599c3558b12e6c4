"""``dz-bench``'s ``live`` section: what watching the loop live costs it (issue 16).

Lockstep PMSM + C4 through the nodes, ``--lockstep-s`` of sim time, without and with the live
view beside it (in the same process, fed by the nodes' in-process taps,
:mod:`dz_control.ros.live.tap`, as ``dz-run --live`` starts it) and one Foxglove client
(its own process, as a viewer is) connected and subscribed to every channel before the run
starts. The two variants alternate within one
invocation (``--repeats`` pairs), so both see the same machine load; the figure is the ratio
of steps/s with to without, per pair (target: at least 0.95), with the messages the client got
and their rate (the display rate, 100 Hz, while the run lasts).

Every run starts after ``gc.collect()``: a finished run's participant otherwise lingers and
slows the next one (see :func:`bench_live`); figures in :data:`dz_control.ros.live.tap.MEASURED`.

The client (:mod:`~dz_control.tools.bench.live_client`) speaks the Foxglove WebSocket protocol
(subprotocol ``foxglove.sdk.v1``) with the ``websockets`` package (``requirements-dev.txt``).
"""
from __future__ import annotations

import gc
import importlib.util
import json
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

from dz_control.errors import RunError
from dz_control.ros.compose import run_scenario
from dz_control.ros.live.beside import SharedTaps, start_beside
from dz_control.tools.bench.figures import spread
from dz_control.tools.bench.live_windows import bench_live_windows
from dz_plant.errors import DriveFault

__all__ = ['LIVE_ON_TIME_DROP', 'LIVE_TARGET_RATIO', 'bench_live', 'bench_live_realtime']

#: Lockstep steps/s with the live view over steps/s without it must be at least this.
LIVE_TARGET_RATIO = 0.95

#: "Realtime on-time ratio unchanged": the view may cost the ratio at most this (median of the
#: pairs' differences). Six times the ratio's run-to-run spread on a host that holds the loop
#: (0.9996-0.9999, session 7).
LIVE_ON_TIME_DROP = 0.002


def _with_client(url: str, run: Callable[[], float]) -> tuple[float, dict[str, int], float]:
    """``run()`` (steps/s) with a client process connected; its counts; the run's wall (s)."""
    if importlib.util.find_spec('websockets') is None:
        raise RunError('dz-bench live needs the websockets package (requirements-dev.txt)')
    proc = subprocess.Popen([sys.executable, '-m', 'dz_control.tools.bench.live_client', url],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert proc.stdin is not None and proc.stdout is not None
    try:
        if proc.stdout.readline().strip() != 'subscribed':
            raise RunError('the Foxglove client of dz-bench live did not subscribe')
        t0 = time.monotonic()
        steps_per_s = run()
        t1 = time.monotonic()
        proc.stdin.write(f'{t0} {t1}\n')
        proc.stdin.close()
        counts = json.loads(proc.stdout.readline() or '{}')
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return steps_per_s, counts, t1 - t0


def bench_live(make_sections: Callable[[], dict[str, dict[str, Any]]],
               make_long: Callable[[], dict[str, dict[str, Any]]],
               repeats: int = 3) -> dict[str, Any]:
    """Lockstep steps/s with the live view and a client against without.

    Args:
        make_sections: Fresh scenario sections of the whole-run pairs.
        repeats: Whole-run pairs (without then with, and with then without, in turn), and
            toggled runs of the judged figure.
        make_long: Fresh sections of a lockstep run of
            :data:`~dz_control.tools.bench.live_windows.RUN_SIM_S` sim seconds (the judged
            figure's runs).

    Returns:
        ``ratio`` (judged: interleaved windows,
        :func:`~dz_control.tools.bench.live_windows.bench_live_windows`), ``ratio_aa`` (that
        method's control), ``ratio_by_run``, ``target_ratio``, ``met`` (median ratio at least
        the target); ``whole_runs``: the pairs of whole runs (``steps_per_s_without``,
        ``steps_per_s_with_live``, ``ratio``, ``client_messages``, ``client_msgs_per_s``),
        kept for what a user sees run to run, too noisy here to judge 5% (see
        :mod:`~dz_control.tools.bench.live_windows`).
    """
    windows = bench_live_windows(make_long, _live_run, runs=repeats)
    ratio = windows['ratio']
    return {'ratio': ratio, 'ratio_aa': windows['ratio_aa'],
            'ratio_by_run': windows['ratio_by_run'], 'window_s': windows['window_s'],
            'run_sim_s': windows['run_sim_s'], 'target_ratio': LIVE_TARGET_RATIO,
            'met': ratio['median'] is not None and ratio['median'] >= LIVE_TARGET_RATIO,
            'client_messages': windows['client_messages'],
            'whole_runs': _whole_run_pairs(make_sections, repeats)}


def _whole_run_pairs(make_sections: Callable[[], dict[str, dict[str, Any]]],
                     repeats: int) -> dict[str, Any]:
    """Pairs of whole lockstep runs, without and with the view (the first figure of issue 16;
    see :func:`bench_live`)."""
    without, with_live, ratios, counts, rates = [], [], [], [], []
    for i in range(repeats):
        # A finished run's ROS context and nodes are freed only by the cycle collector; until
        # then its DDS participant (8 threads) lives on, with readers on the loop's topics,
        # and every later run in this process delivers each message to them too. Measured:
        # five 3 s lockstep runs in one process made 9,971, 4,336, 3,026, 1,717, 1,712
        # steps/s (threads 5, 16, 24, 32, 40), and 8,776, 12,013, 13,282, 10,577, 13,252 with
        # gc.collect() before each. Without it the second run of each pair (with the view)
        # was the slower one whatever the view cost.
        # Alternate which run of a pair goes first (odd pairs: with the view first): the host
        # drifts over a bench, and a fixed order put that drift into the ratio.
        if i % 2 == 0:
            base = _plain_run(make_sections)
        live, got, wall = _live_run(make_sections)
        if i % 2 == 1:
            base = _plain_run(make_sections)
        without.append(base)
        with_live.append(live)
        ratios.append(live / base)
        counts.append(float(got.get('messages', 0)))
        rates.append(got.get('in_window', 0) / wall if wall > 0 else 0.0)
    return {'steps_per_s_without': spread(without), 'steps_per_s_with_live': spread(with_live),
            'ratio': spread(ratios), 'client_messages': spread(counts),
            'client_msgs_per_s': spread(rates)}


def bench_live_realtime(make_sections: Callable[[], dict[str, dict[str, Any]]],
                        repeats: int = 2) -> dict[str, Any]:
    """The realtime on-time ratio with the live view and a client beside the run against
    without (issue 16: "realtime on-time ratio unchanged"), in pairs whose order alternates.

    In realtime the view is fed by dz-run's recorder, as ``dz-run --live`` feeds it
    (:meth:`~dz_control.ros.live.tap.LiveTaps.attach_recorder`: no DDS reader of its own on
    the loop's topics). A run that faulted (on a host too
    slow for the loop, it may fault before sample 0) gives no ratio and is counted.

    Returns:
        ``on_time_without``, ``on_time_with_live`` and ``on_time_delta`` (with minus without,
        per pair in which both gave a ratio), each median and spread; ``faults`` and, apart,
        ``faults_without`` / ``faults_with_live``, with ``failures`` (each failed run's
        variant and error); ``target_delta``; ``met`` (the median
        difference within :data:`LIVE_ON_TIME_DROP` and no more faults with the view than
        without; ``None`` when no pair gave a difference); and ``client_messages`` (what the
        client got from each run with the view).
    """
    without: list[float] = []
    with_live: list[float] = []
    deltas: list[float] = []
    messages: list[float] = []
    faults_without = faults_with_live = 0
    failures: list[dict[str, str]] = []

    def plain_once() -> float | None:
        return _faulted_none(lambda: _plain_run(make_sections, _on_time), failures, 'without')

    for i in range(repeats):
        if i % 2 == 0:
            base = plain_once()
        got: dict[str, Any] = {}

        def live_once() -> float:
            value, counts, _ = _live_run(make_sections, _on_time)
            got.update(counts)
            return value
        live = _faulted_none(live_once, failures, 'with_live')
        messages.append(float(got.get('messages', 0)))
        if i % 2 == 1:
            base = plain_once()
        faults_without += base is None
        faults_with_live += live is None
        without += [] if base is None else [base]
        with_live += [] if live is None else [live]
        if base is not None and live is not None:
            deltas.append(live - base)
    delta = spread(deltas)
    # Unchanged: the pairs' median difference within the drop, and no run more faulted with
    # the view than without (a faulted run gives no ratio, so its pair gives no difference:
    # counted apart, a fault with the view would otherwise leave the figure unharmed).
    met = (False if faults_with_live > faults_without
           else None if delta['median'] is None
           else delta['median'] >= -LIVE_ON_TIME_DROP)
    return {'on_time_without': spread(without), 'on_time_with_live': spread(with_live),
            'on_time_delta': delta, 'faults': faults_without + faults_with_live,
            'faults_without': faults_without, 'faults_with_live': faults_with_live,
            'target_delta': -LIVE_ON_TIME_DROP, 'met': met, 'failures': failures,
            'client_messages': spread(messages)}


def _steps_per_s(summary: dict[str, Any]) -> float:
    return float(summary['steps_per_s'])


def _on_time(summary: dict[str, Any]) -> float:
    return float(summary['realtime']['on_time_ratio'])


def _faulted_none(run: Callable[[], float], failures: list[dict[str, str]],
                  variant: str) -> float | None:
    """``run()``, or ``None`` when the run faulted or could not start (its figure does not
    exist: on a host too slow for the loop, plant/reset may go unanswered); what stopped it
    is appended to ``failures`` as ``{'variant', 'error'}`` (a count alone did not say
    whether the view's run faulted mid-run or never started)."""
    try:
        return run()
    except (DriveFault, RunError) as err:
        failures.append({'variant': variant, 'error': f'{type(err).__name__}: {err}'})
        return None


def summary_of(result: Any) -> dict[str, Any]:
    """A run's summary, or the drive fault it ended in raised: ``run_scenario`` returns a run
    that faulted after sample 0 with its summary (and ``failure``), and an on-time ratio of
    the samples before the fault is no figure of the loop (one such run, 515 ticks, was
    counted as 0.996). A realtime run that did not hold keeps its ratio: that is the figure."""
    if isinstance(result.failure, DriveFault):
        raise result.failure
    return result.summary


def _plain_run(make_sections: Callable[[], dict[str, dict[str, Any]]],
               figure: Callable[[dict[str, Any]], float] = _steps_per_s) -> float:
    """The figure (default steps/s) of one run without the view."""
    gc.collect()
    return figure(summary_of(run_scenario('pmsm', make_sections())))


def _live_run(make_sections: Callable[[], dict[str, dict[str, Any]]],
              figure: Callable[[dict[str, Any]], float] = _steps_per_s,
              watch: Callable[[SharedTaps], Callable[[], None]] | None = None,
              ) -> tuple[float, dict[str, Any], float]:
    """The figure (default steps/s) of one run with the view beside it and a client
    connected, what the client got, and its wall time. ``watch(taps)``, given, is started
    with the view and returns what stops it, called when the run ends (the interleaved
    windows' toggler, :mod:`~dz_control.tools.bench.live_windows`)."""
    gc.collect()
    taps = SharedTaps()
    halt, url = start_beside(0, 'pmsm', announce=False, taps=taps)
    unwatch = watch(taps) if watch is not None else None
    try:
        return _with_client(url, lambda: figure(summary_of(run_scenario(
            'pmsm', make_sections(), taps=taps))))
    finally:
        if unwatch is not None:
            unwatch()
        halt()
        gc.collect()
