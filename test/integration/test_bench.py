"""dz-bench runs end to end and writes every figure of issue 7 (not their values)."""
from __future__ import annotations

import json

import pytest

from dz_control.tools.bench import main

REQUIRED = {
    'realtime': ('rate_hz', 'jitter_p50_us', 'jitter_p99_us', 'jitter_max_us', 'latency_p50_us',
                 'latency_p99_us', 'on_time_ratio', 'late_ticks', 'cpu_percent'),
    'lockstep': ('steps_per_s', 'realtime_factor', 'deterministic'),
    'offline': ('single_run_realtime_factor', 'batch_run_seconds_per_s', 'batch_by_n'),
    'recording': ('sustained_msgs_per_s', 'lost', 'offline_msgs_per_s'),
    'memory': ('rss_growth_mb',),
}


@pytest.mark.perf
def test_dz_bench_writes_every_figure(tmp_path):
    out = tmp_path / 'bench.json'
    assert main(['--json', str(out), '--repeats', '1', '--realtime-s', '3',
                 '--lockstep-s', '0.5']) == 0
    figures = json.loads(out.read_text())
    for section, keys in REQUIRED.items():
        assert section in figures, section
        for key in keys:
            assert key in figures[section], f'{section}.{key}'
    assert figures['lockstep']['deterministic'] is True
    assert set(figures['offline']['batch_by_n']) == {'1', '100', '1000'}
