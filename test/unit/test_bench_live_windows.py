"""dz-bench live's judged figure (dz_control/tools/bench/live_windows.py): each taps-on window
against the mean of its two off neighbours, so a host whose speed drifts over the run cancels
out, and a run whose windows were never toggled (A/A) gives 1."""
from __future__ import annotations

import math
import statistics

import pytest

from dz_control.tools.bench.live_windows import window_ratios


def _windows(speed, cost: float, n: int = 60, wall: float = 0.1):
    """Alternating on/off windows (on first) of a loop whose speed (steps/s) follows
    ``speed(i)`` and which the taps slow by ``cost`` (a fraction) when on."""
    out = []
    for i in range(n):
        on = i % 2 == 0
        out.append((on, int(speed(i) * wall * (1.0 - cost if on else 1.0)), wall))
    return out


def test_a_constant_cost_is_measured_as_it_is():
    ratios = window_ratios(_windows(lambda i: 20_000.0, cost=0.04))
    assert len(ratios) == 29   # every on window but the first (no neighbour before it)
    assert statistics.median(ratios) == pytest.approx(0.96, abs=1e-3)


def test_a_host_that_changes_speed_slowly_does_not_bias_the_figure():
    # The host's speed swings 1.7x over the run (as this guest's does in 0.2-1 s phases).
    def host(i: int) -> float:
        return 14_000.0 + 6_000.0 * math.sin(i / 10.0)
    assert statistics.median(window_ratios(_windows(host, cost=0.0))) == pytest.approx(1.0,
                                                                                        abs=0.01)
    assert statistics.median(window_ratios(_windows(host, cost=0.05))) == pytest.approx(0.95,
                                                                                         abs=0.01)


def test_windows_without_steps_or_out_of_order_give_no_ratio():
    w = [(False, 100, 0.1), (True, 0, 0.1), (False, 100, 0.1), (True, 90, 0.1),
         (True, 90, 0.1), (False, 100, 0.1)]
    assert window_ratios(w) == []   # an on window with no steps; two on windows side by side
    assert window_ratios([]) == []
