"""dz-bench live's realtime pairs: the on-time ratio with the view against without, per pair,
with a faulted run counted and left out (the runs themselves are replaced: the pairing is the
subject; `make bench-test` runs the real ones)."""
from __future__ import annotations

import json
from typing import Any

import pytest

from dz_control.tools.bench import live
from dz_plant.errors import DriveFault


@pytest.fixture
def fake_runs(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Runs that give on-time 0.9990 without the view and 0.9985 with it, the second run with
    the view faulting; returns the order the runs came in."""
    order: list[str] = []
    with_view = {'n': 0}

    def run_scenario(name: str, sections: dict[str, Any], taps: Any = None) -> Any:
        kind = 'live' if taps is not None else 'plain'
        order.append(kind)
        if kind == 'live':
            with_view['n'] += 1
            if with_view['n'] == 2:
                raise DriveFault('following error |e| = 0.2 > 0.05')
        ratio = 0.9985 if kind == 'live' else 0.9990
        return type('R', (), {'summary': {'realtime': {'on_time_ratio': ratio},
                                          'steps_per_s': 1.0}, 'failure': None})()

    monkeypatch.setattr(live, 'run_scenario', run_scenario)
    monkeypatch.setattr(live, 'SharedTaps', lambda: object())
    monkeypatch.setattr(live, 'start_beside', lambda *a, **k: ((lambda: None), 'ws://x'))
    monkeypatch.setattr(live, '_with_client', lambda url, run: (run(), {}, 1.0))
    return order


def test_realtime_pairs_alternate_their_order_and_leave_a_faulted_run_out(fake_runs):
    out = live.bench_live_realtime(lambda: {}, repeats=3)
    # Pair 1 plain first, pair 2 live first, pair 3 plain first.
    assert fake_runs == ['plain', 'live', 'live', 'plain', 'plain', 'live']
    assert out['faults'] == 1
    assert (out['faults_without'], out['faults_with_live']) == (0, 1)
    assert out['failures'] == [{'variant': 'with_live',
                                'error': 'DriveFault: following error |e| = 0.2 > 0.05'}]
    assert out['on_time_without']['n'] == 3 and out['on_time_with_live']['n'] == 2
    assert out['on_time_delta']['n'] == 2  # the pair with the faulted run gives no difference
    assert out['on_time_delta']['median'] == pytest.approx(-0.0005)
    assert out['on_time_delta']['median'] >= -live.LIVE_ON_TIME_DROP
    # Within the drop, but the view's runs faulted more often than the others: not unchanged.
    assert out['met'] is False
    json.dumps(out, allow_nan=False)


def test_realtime_pairs_meet_the_target_within_the_drop_and_no_extra_fault(fake_runs,
                                                                           monkeypatch):
    def run_scenario(name: str, sections: dict[str, Any], taps: Any = None) -> Any:
        ratio = 0.9985 if taps is not None else 0.9990  # a drop of 0.0005, no fault
        return type('R', (), {'summary': {'realtime': {'on_time_ratio': ratio}},
                              'failure': None})()
    monkeypatch.setattr(live, 'run_scenario', run_scenario)
    out = live.bench_live_realtime(lambda: {}, repeats=2)
    assert out['met'] is True and out['target_delta'] == -live.LIVE_ON_TIME_DROP

    def costly(name: str, sections: dict[str, Any], taps: Any = None) -> Any:
        ratio = 0.9960 if taps is not None else 0.9990  # a drop of 0.003: beyond 0.002
        return type('R', (), {'summary': {'realtime': {'on_time_ratio': ratio}},
                              'failure': None})()
    monkeypatch.setattr(live, 'run_scenario', costly)
    assert live.bench_live_realtime(lambda: {}, repeats=2)['met'] is False


def test_no_ratio_at_all_is_null_not_nan(fake_runs, monkeypatch):
    def always_faults(*a: Any, **k: Any) -> Any:
        raise DriveFault('x')
    monkeypatch.setattr(live, 'run_scenario', always_faults)
    out = live.bench_live_realtime(lambda: {}, repeats=2)
    assert out['faults'] == 4 and out['on_time_delta'] == {'median': None, 'min': None,
                                                           'max': None, 'n': 0}
    assert out['met'] is None  # no difference measured: neither met nor missed
    json.dumps(out, allow_nan=False)


def test_a_run_that_faulted_after_sample_0_is_a_fault_not_a_ratio(fake_runs, monkeypatch):
    """run_scenario returns a run that faulted after sample 0 with its summary and
    ``failure``: its ratio (of the ticks before the fault) must not be counted."""
    def faults_after_start(name: str, sections: dict[str, Any], taps: Any = None) -> Any:
        failure = DriveFault('following error') if taps is not None else None
        return type('R', (), {'summary': {'realtime': {'on_time_ratio': 0.996}},
                              'failure': failure})()
    monkeypatch.setattr(live, 'run_scenario', faults_after_start)
    out = live.bench_live_realtime(lambda: {}, repeats=2)
    assert (out['faults_without'], out['faults_with_live']) == (0, 2)
    # No pair gave a difference, but only the view's runs faulted: missed, not undecided.
    assert out['on_time_with_live']['n'] == 0 and out['met'] is False
