"""Offline speed benchmarks of the pure core (issue 7, ``offline.*`` keys of ``dz-bench``).

* :func:`bench_single_run`: one PMSM AFRC run (``config/pmsm.yaml``, C4: AFRC + smooth
  inverse), 10 s of sim time = 20,000 samples at 2 kHz, through
  :func:`dz_control.simulate.simulate`; figure: real-time factor = sim time / wall time.
* :func:`bench_batch`: :func:`dz_control.batch.simulate_batch` of the same scenario for
  ``N`` runs with per-run variations (dead-zone estimates, inertia, Coulomb and static friction,
  each nominal +-20 % uniform); figure: run-seconds per wall second = ``N * 10 s / wall``.

Each figure is the median over ``repeats`` runs in this process with its min and max. Wall
time is ``time.perf_counter`` around the loop alone (parameter building and validation
included for the batch, the scenario file read excluded). Run as
``python -m dz_control.tools.bench_offline [--repeats R] [--json PATH]``.
"""
from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from dz_control.batch import simulate_batch
from dz_control.fileio import write_json_atomic
from dz_control.sweep import PRESETS, Distribution, nominal_value
from dz_control.scenario import load_scenario
from dz_control.simulate import simulate

__all__ = ['BATCH_TARGET', 'SINGLE_RUN_TARGET', 'bench_batch', 'bench_single_run', 'main']

#: Issue 7 targets: real-time factor of one run, run-seconds per second of a batch of 1000.
SINGLE_RUN_TARGET = 200.0
BATCH_TARGET = 20000.0


def _spread(values: Sequence[float]) -> dict[str, Any]:
    return {'median': float(statistics.median(values)), 'min': float(min(values)),
            'max': float(max(values)), 'repeats': len(values),
            'values': [float(v) for v in values]}


def bench_single_run(repeats: int = 3, duration_s: float = 10.0,
                     scenario: str = 'pmsm') -> dict[str, Any]:
    """Real-time factor of one offline closed-loop run (PMSM AFRC by default).

    Returns:
        ``{'single_run_realtime_factor': {median, min, max, repeats, values}, 'wall_s': {...},
        'samples', 'duration_s', 'target', 'met'}``.
    """
    sections = load_scenario(scenario)
    walls = []
    samples = 0
    for _ in range(repeats):
        start = time.perf_counter()
        trace = simulate(sections['plant'], sections['controller'], duration_s)
        walls.append(time.perf_counter() - start)
        samples = len(trace.t)
    factor = _spread([duration_s / w for w in walls])
    return {'single_run_realtime_factor': factor, 'wall_s': _spread(walls), 'samples': samples,
            'duration_s': duration_s, 'target': SINGLE_RUN_TARGET,
            'met': factor['median'] >= SINGLE_RUN_TARGET}


def bench_variations(n: int, seed: int = 0, scenario: str = 'pmsm') -> dict[str, np.ndarray]:
    """The benchmark's per-run variations: each of the sweep presets' parameters +-20 %."""
    sections = load_scenario(scenario)
    rng = np.random.default_rng(seed)
    keys = sorted(k for group in PRESETS.values() for k in group)
    dist = Distribution('rel', -0.2, 0.2)
    return {k: dist.sample(rng, n, nominal_value(sections, k)) for k in keys}


def bench_batch(ns: Sequence[int] = (1, 100, 1000), repeats: int = 3, duration_s: float = 10.0,
                scenario: str = 'pmsm') -> dict[str, Any]:
    """Run-seconds per wall second of the batch engine for each ``N`` in ``ns``.

    Returns:
        ``{'batch_by_n': {str(N): {median, min, max, repeats, values, wall_s_median}},
        'batch_run_seconds_per_s': <the N = 1000 entry, or the largest N>, 'duration_s',
        'target', 'met'}``.
    """
    sections = load_scenario(scenario)
    by_n: dict[str, Any] = {}
    for n in ns:
        rates, walls = [], []
        for r in range(repeats):
            var = bench_variations(n, seed=r, scenario=scenario)
            start = time.perf_counter()
            res = simulate_batch(sections['plant'], sections['controller'], duration_s, var)
            wall = time.perf_counter() - start
            walls.append(wall)
            rates.append(n * res.duration_s / wall)
        entry = _spread(rates)
        entry['wall_s_median'] = float(statistics.median(walls))
        by_n[str(n)] = entry
    key = '1000' if '1000' in by_n else str(max(ns))
    return {'batch_by_n': by_n, 'batch_run_seconds_per_s': by_n[key], 'batch_n': int(key),
            'duration_s': duration_s, 'target': BATCH_TARGET,
            'met': by_n[key]['median'] >= BATCH_TARGET}


def main(argv: Sequence[str] | None = None) -> int:
    """Print the offline figures (and write them as JSON with ``--json PATH``)."""
    p = argparse.ArgumentParser(prog='python -m dz_control.tools.bench.offline',
                                description='Offline speed of the pure core (issue 7).')
    p.add_argument('--repeats', type=int, default=3)
    p.add_argument('--duration', type=float, default=10.0, help='sim time per run (s)')
    p.add_argument('--ns', default='1,100,1000', help='batch sizes, comma separated')
    p.add_argument('--json', default=None, metavar='PATH')
    args = p.parse_args(argv)
    single = bench_single_run(args.repeats, args.duration)
    batch = bench_batch([int(v) for v in args.ns.split(',')], args.repeats, args.duration)
    f = single['single_run_realtime_factor']
    print(f'single run ({single["samples"]} samples): real-time factor {f["median"]:.1f} '
          f'(min {f["min"]:.1f}, max {f["max"]:.1f}), target {SINGLE_RUN_TARGET:g}')
    for n, e in batch['batch_by_n'].items():
        print(f'batch N={n:>5}: {e["median"]:9.0f} run-s/s (min {e["min"]:.0f}, max '
              f'{e["max"]:.0f}), wall {e["wall_s_median"]:.2f} s')
    print(f'batch target {BATCH_TARGET:g} run-s/s at N = {batch["batch_n"]}: '
          f'{"met" if batch["met"] else "missed"}')
    if args.json:
        write_json_atomic(args.json, {'offline': {
            'single_run_realtime_factor': f, 'batch_run_seconds_per_s':
                batch['batch_run_seconds_per_s'], 'batch_by_n': batch['batch_by_n']}})
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
