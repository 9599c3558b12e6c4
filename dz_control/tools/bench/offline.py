"""Offline speed benchmarks of the compiled core (``offline.*`` and ``startup.*`` of ``dz-bench``).

* :func:`bench_single_run`: one PMSM AFRC run (``config/pmsm.yaml``, C4: AFRC + smooth
  inverse), 10 s of sim time = 20,000 samples at 2 kHz, through
  :func:`dz_control.simulate.simulate`; figure: real-time factor = sim time / wall time.
* :func:`bench_batch`: :func:`dz_control.batch.simulate_batch` of the same scenario for
  ``N`` runs with per-run variations (dead-zone estimates, inertia, Coulomb and static friction,
  each nominal +-20 % uniform); figure: run-seconds per wall second = ``N * 10 s / wall``.

* :func:`bench_per_sample`: the plant step and the control step kernels called from Python
  (what a node pays per sample), and the same through ``PlantSimulator.step`` and
  ``ControlLaw.compute``.
* :func:`bench_thread_scaling`: the batch engine on 2 threads against 1.
* :func:`bench_startup`: a node process's start to its first sample with the kernel cache warm,
  and a fresh install's compile (an empty cache).

Each figure is the median over ``repeats`` runs in this process with its min and max. Wall
time is ``time.perf_counter`` around the loop alone (parameter building and validation
included for the batch, the scenario file read excluded). Run as
``python -m dz_control.tools.bench.offline [--repeats R] [--json PATH]``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from dz_control.batch import simulate_batch
from dz_control.config import ControlLaw, build_control_law
from dz_control.controllers.base import Controller, MeasuredState
from dz_control.inverse import DeadZoneEstimate
from dz_control.kernels.control import control_step
from dz_control.fileio import write_json_atomic
from dz_control.sweep import PRESETS, Distribution, nominal_value
from dz_control.scenario import load_scenario
from dz_control.reference import MultiSine, ReferenceSample
from dz_control.simulate import closed_loop, simulate
from dz_plant.config import build_plant
from dz_plant.kernels.plant import plant_step

__all__ = ['BATCH_TARGET', 'SINGLE_RUN_TARGET', 'bench_batch', 'bench_per_sample',
           'bench_python_controller',
           'bench_single_run', 'bench_startup', 'bench_thread_scaling', 'main']

#: Targets: real-time factor of one run, run-seconds per second of a batch of 1000 on 2 cores,
#: plant + control step from Python (us), 2-thread over 1-thread batch speed, warm start (s).
SINGLE_RUN_TARGET = 500.0
BATCH_TARGET = 2000.0
PER_SAMPLE_TARGET_US = 3.0
THREAD_SCALING_TARGET = 1.8
WARM_START_TARGET_S = 1.0


def _spread(values: Sequence[float]) -> dict[str, Any]:
    return {'median': float(statistics.median(values)), 'min': float(min(values)),
            'max': float(max(values)), 'repeats': len(values),
            'values': [float(v) for v in values]}


@dataclass(frozen=True)
class _PythonPDGains:
    k_p: float = 50.0
    k_d: float = 2.0


class _PythonPD(Controller):
    """A plain-Python controller (what a user's plug-in is): PD on the PMSM's angle error."""

    name = 'python_pd'
    params_type = _PythonPDGains

    def reset(self) -> None:
        pass

    def step(self, state: MeasuredState, ref: ReferenceSample, dt: float) -> float:
        return (-self.params.k_p * (state.position[0] - ref.position)
                - self.params.k_d * (state.velocity[0] - ref.velocity))


def bench_python_controller(repeats: int = 3, duration_s: float = 2.0) -> dict[str, Any]:
    """Real-time factor of a PMSM run whose controller is written in Python (it runs sample by
    sample; the plant, reference and inverse stay compiled), beside the compiled AFRC's."""
    sections = load_scenario('pmsm')
    factors = []
    for r in range(repeats + 1):  # the first run loads the wrappers' kernels, untimed
        _, sim = build_plant(sections['plant'])
        law = ControlLaw(_PythonPD(None, sim.model), 'smooth', DeadZoneEstimate(), 100.0,
                         MultiSine())
        samples = int(round(duration_s / sim.dt))
        start = time.perf_counter()
        closed_loop(sim, law, samples if r else 10)
        if r:
            factors.append(duration_s / (time.perf_counter() - start))
    return {'python_controller_realtime_factor': _spread(factors), 'duration_s': duration_s}


def bench_per_sample(repeats: int = 3, calls: int = 20000) -> dict[str, Any]:
    """Per-sample cost (us) of the PMSM plant step and the AFRC + smooth control step called
    from Python: the kernels themselves (``per_sample_us``) and through the Python wrappers."""
    sections = load_scenario('pmsm')
    _, sim = build_plant(sections['plant'])
    law, _ = build_control_law(sections['controller'])
    c, st, buf = sim.kernel_arrays()
    pos, vel = np.array([0.1]), np.array([0.2])

    def plant() -> None:
        plant_step(c, st, buf, 0.1, True)

    def control() -> None:
        control_step(law.cc, law.cs, 0.3, pos, vel, 5e-4, law.out)

    def wrappers() -> None:
        sim.step(0.1)
        law.compute(0.3, pos, vel, 5e-4)

    out: dict[str, Any] = {}
    for key, fn in (('plant_step_us', plant), ('control_step_us', control),
                    ('wrappers_us', wrappers)):
        fn()
        out[key] = _spread([timeit.timeit(fn, number=calls) / calls * 1e6
                            for _ in range(repeats)])
        sim.reset()
        law.reset()
    total = [p + q for p, q in zip(out['plant_step_us']['values'],
                                   out['control_step_us']['values'])]
    out['per_sample_us'] = _spread(total)
    out['target_us'] = PER_SAMPLE_TARGET_US
    out['met'] = out['per_sample_us']['median'] <= PER_SAMPLE_TARGET_US
    return out


def bench_thread_scaling(n: int = 200, duration_s: float = 10.0,
                         repeats: int = 3) -> dict[str, Any]:
    """The batch engine's run-seconds per second on 2 threads over 1 thread (same runs)."""
    sections = load_scenario('pmsm')
    var = bench_variations(n)
    simulate_batch(sections['plant'], sections['controller'], 0.01, bench_variations(2))
    ratios, one, two = [], [], []
    threads = numba.get_num_threads()
    try:
        for _ in range(repeats):
            rates = []
            for k in (1, 2):
                numba.set_num_threads(min(k, numba.config.NUMBA_NUM_THREADS))
                res = simulate_batch(sections['plant'], sections['controller'], duration_s, var)
                rates.append(res.run_seconds_per_s)
            one.append(rates[0])
            two.append(rates[1])
            ratios.append(rates[1] / rates[0])
    finally:
        numba.set_num_threads(threads)
    return {'batch_thread_scaling': _spread(ratios), 'one_thread_run_seconds_per_s': _spread(one),
            'two_threads_run_seconds_per_s': _spread(two), 'n': n, 'duration_s': duration_s,
            'target': THREAD_SCALING_TARGET,
            'met': statistics.median(ratios) >= THREAD_SCALING_TARGET}


_FIRST_SAMPLE = (
    'import time; t = time.perf_counter()\n'
    'from dz_control.config import build_control_law\n'
    'from dz_control.scenario import load_scenario\n'
    'from dz_plant.config import build_plant\n'
    "s = load_scenario('pmsm')\n"
    "_, sim = build_plant(s['plant']); law, _ = build_control_law(s['controller'])\n"
    'm = sim.measure(); sim.step(law.compute(m.t, m.position, m.velocity, sim.dt).voltage)\n'
    'print(time.perf_counter() - t)\n')


def bench_startup(repeats: int = 3) -> dict[str, Any]:
    """A fresh process's time to its first closed-loop sample (s): imports, building the plant
    and the law, one control and one plant step. ``node_warm_s`` with the kernel cache filled,
    ``cold_compile_s`` with an empty cache (a fresh install compiles every entry point)."""
    def once(env: dict[str, str]) -> float:
        proc = subprocess.run([sys.executable, '-c', _FIRST_SAMPLE], env=env,
                              capture_output=True, text=True, check=True)
        return float(proc.stdout.strip().splitlines()[-1])

    warm_env = dict(os.environ)
    once(warm_env)  # fill the cache
    warm = [once(warm_env) for _ in range(repeats)]
    with tempfile.TemporaryDirectory(prefix='dz-bench-numba-') as tmp:
        cold = once({**os.environ, 'NUMBA_CACHE_DIR': tmp})
    return {'node_warm_s': _spread(warm), 'cold_compile_s': _spread([cold]),
            'warm_target_s': WARM_START_TARGET_S,
            'met': statistics.median(warm) <= WARM_START_TARGET_S}


def bench_single_run(repeats: int = 3, duration_s: float = 10.0,
                     scenario: str = 'pmsm') -> dict[str, Any]:
    """Real-time factor of one offline closed-loop run (PMSM AFRC by default).

    Returns:
        ``{'single_run_realtime_factor': {median, min, max, repeats, values}, 'wall_s': {...},
        'samples', 'duration_s', 'target', 'met'}``.
    """
    sections = load_scenario(scenario)
    simulate(sections['plant'], sections['controller'], 0.01)  # compiled or loaded before timing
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
    simulate_batch(sections['plant'], sections['controller'], 0.01, bench_variations(2))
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
    p.add_argument('--force', action='store_true', help='replace an existing --json file')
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
        write_json_atomic(args.json, overwrite=args.force, data={'offline': {
            'single_run_realtime_factor': f, 'batch_run_seconds_per_s':
                batch['batch_run_seconds_per_s'], 'batch_by_n': batch['batch_by_n']}})
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
