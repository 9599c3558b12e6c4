"""dz-bench runs end to end and writes every figure (not their values), as strict JSON."""
from __future__ import annotations

import json

import pytest

from dz_control.tools.bench import main

REQUIRED = {
    'realtime': ('rate_hz', 'jitter_p50_us', 'jitter_p99_us', 'jitter_max_us', 'latency_p50_us',
                 'latency_p99_us', 'on_time_ratio', 'late_ticks', 'cpu_percent', 'missed',
                 'stale', 'skipped_states', 'torque_off_events', 'rmse_ratio_to_lockstep',
                 'under_cpu_hog', 'platform_baseline', 'platform_baseline_round_trip',
                 'platform_baseline_round_trip_link', 'outcomes', 'bag_consistent'),
    'lockstep': ('steps_per_s', 'realtime_factor', 'deterministic',
                 'plant_with_trivial_responder_steps_per_s'),
    'offline': ('single_run_realtime_factor', 'per_sample_us', 'batch_run_seconds_per_s',
                'batch_thread_scaling', 'batch_by_n', 'python_controller_realtime_factor'),
    'startup': ('node_warm_s', 'cold_compile_s'),
    'dask': ('run_seconds_per_s', 'in_process_run_seconds_per_s', 'workers'),
    'recording': ('sustained_msgs_per_s', 'lost', 'offline_msgs_per_s'),
    'memory': ('rss_growth_mb',),
    'live': ('ratio', 'met', 'realtime'),
}


@pytest.mark.perf
def test_dz_bench_writes_every_figure(tmp_path):
    out = tmp_path / 'bench.json'
    assert main(['--json', str(out), '--repeats', '1', '--realtime-s', '3',
                 '--lockstep-s', '0.5']) == 0
    def refuse(name: str) -> None:
        raise ValueError(f'non-strict JSON constant {name}')
    figures = json.loads(out.read_text(), parse_constant=refuse)
    for section, keys in REQUIRED.items():
        assert section in figures, section
        for key in keys:
            assert key in figures[section], f'{section}.{key}'
    assert figures['lockstep']['deterministic'] is True
    rt = figures['realtime']
    assert set(rt['cpu_percent']) >= {'plant', 'controller', 'plant_plus_controller'}
    # Beside a CPU hog a run holds or faults with its code; it never diverges silently.
    for run in rt['under_cpu_hog']:
        assert run['outcome'] in ('held', 'not_held', 'fault', 'no_start'), run
        if run['outcome'] not in ('fault', 'no_start'):
            assert run['bag_consistent'], run
    live_rt = figures['live']['realtime']
    assert {'on_time_without', 'on_time_with_live', 'on_time_delta', 'faults'} <= set(live_rt)
    assert live_rt['met'] in (True, False, None)
    assert set(figures['offline']['batch_by_n']) == {'1', '100', '1000'}
    for key in ('single_run_realtime_factor', 'per_sample_us', 'batch_run_seconds_per_s'):
        entry = figures['offline'][key]
        assert entry['min'] <= entry['median'] <= entry['max'], key


@pytest.mark.realtime
@pytest.mark.parametrize('transport', ['dds', 'link'])
def test_platform_round_trip_answers_every_ping_and_reports_it_as_the_loop_is_reported(
        transport):
    """The bare 2 kHz round trip (dz-bench's platform_baseline_round_trip, and _link over the
    loop link's pipes) runs between two processes and reports its figures; judged loosely
    (wall clock on a shared host)."""
    import os
    import threading

    from dz_control.ros.round_trip import ROUND_TRIP_FIGURES, platform_round_trip
    placed = (os.sched_getaffinity(0), os.sched_getscheduler(threading.get_native_id()))
    trip = platform_round_trip(1.0, transport)
    # Both sides are child processes: the caller keeps its CPUs and its scheduling (a first
    # version pinged from the caller and left dz-bench under SCHED_FIFO on the loop's CPU).
    assert (os.sched_getaffinity(0), os.sched_getscheduler(threading.get_native_id())) == placed
    assert 'error' not in trip, trip
    assert set(ROUND_TRIP_FIGURES) <= set(trip) and isinstance(trip['placement'], str)
    assert 0.5 < trip['on_time_ratio'] <= 1.0, trip       # the echo answers in-period
    assert 0.0 < trip['latency_p50_us'] <= trip['latency_p99_us'], trip
    assert trip['jitter_p99_us'] >= 0.0 and 0.0 < trip['cpu_percent'] <= 200.0, trip
    json.dumps(trip, allow_nan=False)
