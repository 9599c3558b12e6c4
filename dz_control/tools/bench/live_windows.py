"""``dz-bench``'s judged live figure: the view's cost to a lockstep run, in interleaved windows
of one run (issue 16: "lockstep steps/s with ``--live`` and one connected client are within 5%
of those without").

Why windows and not whole runs: on this 2-core guest the host's speed moves by up to 1.7x in
phases of 0.2-1 s (a pure-Python loop timed in 0.2 s blocks: 11 ms, then 18-21 ms, then 11 ms
again, whatever the idle before it; 2026-12-25), and every function of a slow lockstep run is
slower by the same factor (cProfile of five runs). Whole lockstep runs without any view then
made 11,067-20,967 steps/s in one process, and pairs of identical runs (A/A) gave ratios of
0.69-1.35: a 5% target cannot be judged from a handful of pairs. Within one run the view's
taps are instead taken off and put back every :data:`WINDOW_S`
(:meth:`~dz_control.ros.live.tap.LiveTaps.pause`): windows next to each other see the same
host phase. Each window with the taps on is compared with the mean of its two neighbours
(off), and the figure is the median of those ratios over :data:`RUN_SIM_S` runs. The view's
process and its Foxglove client (:mod:`~dz_control.tools.bench.live_client`) are there for the
whole run; with the taps off the view has nothing new to send, so an off window is the loop as
it runs without the view. The method's own error is measured in the same invocation: a run
whose windows are labelled alike but never toggled (A/A) must give 1 (measured in five such
runs: 0.998, 1.021, 1.002, 0.997, 1.003).
"""
from __future__ import annotations

import statistics
import threading
import time
from collections.abc import Callable
from typing import Any

from dz_control.ros.live.shared import SharedTaps
from dz_control.tools.bench.figures import spread

__all__ = ['RUN_SIM_S', 'WINDOW_S', 'LiveRun', 'Window', 'bench_live_windows', 'window_ratios']

#: Window length (wall s): 2,000 lockstep steps at 20,000 steps/s, shorter than the host's
#: speed phases (0.2-1 s).
WINDOW_S = 0.1
#: Sim seconds of each run: 8-15 s of wall at 13,000-25,000 steps/s, 80-150 windows.
RUN_SIM_S = 200.0

#: One window: taps on, steps made, wall seconds.
Window = tuple[bool, int, float]


def window_ratios(windows: list[Window]) -> list[float]:
    """Steps/s of each taps-on window over the mean of its two neighbours' (off).

    Args:
        windows: In time order, on and off alternating.

    Returns:
        One ratio per on window with an off window on each side, both with steps.
    """
    out = []
    for i in range(1, len(windows) - 1):
        on, steps, wall = windows[i]
        before, after = windows[i - 1], windows[i + 1]
        if not on or before[0] or after[0] or min(steps, before[1], after[1]) <= 0:
            continue
        out.append((steps / wall) / ((before[1] / before[2] + after[1] / after[2]) / 2))
    return out


#: One run with the view and a client: ``live_run(make_sections, watch=...)`` gives the run's
#: figure, what the client got and the wall time (``live._live_run``).
LiveRun = Callable[..., tuple[float, dict[str, Any], float]]


def _windowed_run(make_sections: Callable[[], dict[str, dict[str, Any]]], live_run: LiveRun,
                  toggle: bool, window_s: float = WINDOW_S) -> tuple[list[Window], dict[str, Any]]:
    """One lockstep run with the view and a client; its windows (the first and the last,
    partial, left out) and what the client got. ``toggle=False``: the A/A control."""
    windows: list[Window] = []
    stop = threading.Event()

    def watch(taps: SharedTaps) -> Callable[[], None]:
        def toggler() -> None:
            while not stop.is_set() and (taps.plant is None or taps.plant.sim.step_index < 10):
                time.sleep(0.005)   # the loop has not started: nothing to time yet
            if stop.is_set():
                return
            sim = taps.plant.sim
            on = True
            t0, s0 = time.monotonic(), sim.step_index
            while not stop.wait(window_s):
                t1, s1 = time.monotonic(), sim.step_index
                windows.append((on, s1 - s0, t1 - t0))
                on = not on
                if toggle:
                    taps.pause(not on)
                t0, s0 = t1, s1

        thread = threading.Thread(target=toggler, name='bench-windows', daemon=True)
        thread.start()

        def unwatch() -> None:
            stop.set()
            thread.join()
        return unwatch

    _, got, _ = live_run(make_sections, watch=watch)
    return windows[1:-1], got


def bench_live_windows(make_sections: Callable[[], dict[str, dict[str, Any]]],
                       live_run: LiveRun, runs: int = 3) -> dict[str, Any]:
    """The view's cost in interleaved windows (see the module docstring).

    Args:
        make_sections: Fresh sections of a lockstep run of :data:`RUN_SIM_S` sim seconds.
        live_run: One run with the view and a client (``live._live_run``).
        runs: Toggled runs; one A/A run more.

    Returns:
        ``ratio`` (all toggled runs' window ratios), ``ratio_by_run`` (each run's median),
        ``ratio_aa`` (the control run's), each ``{median, min, max, n}``; ``window_s``,
        ``run_sim_s``; ``client_messages`` (per toggled run).
    """
    pooled: list[float] = []
    by_run: list[float] = []
    messages: list[float] = []
    aa: list[float] = []
    for i in range(runs + 1):
        control = i == runs // 2          # the A/A run in the middle of the invocation
        windows, got = _windowed_run(make_sections, live_run, toggle=not control)
        ratios = window_ratios(windows)
        if control:
            aa = ratios
            continue
        pooled += ratios
        if ratios:
            by_run.append(statistics.median(ratios))
        messages.append(float(got.get('messages', 0)))
    return {'ratio': spread(pooled), 'ratio_by_run': spread(by_run), 'ratio_aa': spread(aa),
            'window_s': WINDOW_S, 'run_sim_s': RUN_SIM_S, 'client_messages': spread(messages)}
