"""The offline benchmark runs end to end and reports every figure (not its numbers)."""
from __future__ import annotations

import numpy as np
import pytest

from dz_control.tools.bench.offline import bench_batch, bench_single_run, bench_variations


@pytest.mark.perf
def test_bench_offline_reports_every_figure() -> None:
    single = bench_single_run(repeats=2, duration_s=0.02)
    f = single['single_run_realtime_factor']
    assert single['samples'] == 40 and f['repeats'] == 2 and f['min'] <= f['median'] <= f['max']
    batch = bench_batch(ns=(1, 3), repeats=2, duration_s=0.02)
    assert set(batch['batch_by_n']) == {'1', '3'} and batch['batch_n'] == 3
    for entry in batch['batch_by_n'].values():
        assert entry['min'] <= entry['median'] <= entry['max'] and entry['median'] > 0.0


def test_bench_variations_are_the_presets_within_20_percent() -> None:
    var = bench_variations(50, seed=1)
    assert 'controller.deadzone.b_n' in var and 'plant.physics.inertia' in var
    ratio = var['plant.physics.inertia'] / 0.045
    assert np.all((ratio >= 0.8) & (ratio <= 1.2)) and ratio.std() > 0.05
