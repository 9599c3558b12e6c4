"""``dz-bench``: speed figures of the loop, the recorder and the offline core (issue 7).

Every figure is the median over ``--repeats`` runs in this one invocation, with its spread
(min and max over the repeats), so variants are compared under the same machine load:

* ``realtime``: plant and controller as two processes over DDS (PMSM + C4), ``--realtime-s``
  of wall time each: achieved tick rate, tick lateness (jitter) p50/p99/max, command latency
  (state publish to command arrival at the plant) p50/p99, on-time ratio (ticks whose command
  answered the previous state), late ticks, CPU per process; resident memory growth of each
  process between 20% of the run and its end.
* ``lockstep``: the same loop in one process, 10 s of sim time: steps/s, real-time factor, and
  determinism (two runs give identical command and state streams, by SHA-256); and the plant
  alone against a trivial responder (the loop's ceiling without the control law).
* ``offline``: the pure core without ROS (:mod:`dz_control.tools.bench.offline`).
* ``recording``: a recorder process against three JointState topics at increasing rates: the
  highest total rate with zero loss, and the offline write rate of the bag writer.
* ``live``: lockstep steps/s with the live view and a Foxglove client against without, judged
  in interleaved windows of one run (:mod:`dz_control.tools.bench.live_windows`), and the
  realtime on-time ratio with and without it (:mod:`dz_control.tools.bench.live`).

``dz-bench --json bench.json`` writes all of it; a table is printed.
"""
from __future__ import annotations

import argparse
import gc
import hashlib
import os
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

from dz_control.bag import BagWriter
from dz_control.distributed import bench_dask
from dz_control.errors import report_error
from dz_control.fileio import check_writable, write_json_atomic
from dz_control.progress import Progress
from dz_control.realtime import loop_cpu_percent
from dz_control.ros.compose import run_scenario
from dz_control.ros.round_trip import ROUND_TRIP_FIGURES, platform_round_trip
from dz_control.ros.probes import (
    REALTIME_FIGURES,
    lockstep_trivial_once,
    realtime_once,
    recording_once,
)
from dz_control.scenario import apply_overrides, load_scenario
from dz_control.tools.bench.figures import spread
from dz_control.tools.bench.live_windows import RUN_SIM_S
from dz_control.tools.bench.live import bench_live, bench_live_realtime
from dz_control.tools.bench.offline import (
    bench_batch,
    bench_per_sample,
    bench_python_controller,
    bench_single_run,
    bench_startup,
    bench_thread_scaling,
)
from dz_plant.errors import DzServoError
from dz_plant.rt import set_realtime_priority, wait_until

__all__ = ['bench_lockstep', 'bench_realtime', 'bench_recording', 'main', 'spread']

#: ``--set NODE.PARAM=VALUE`` overrides applied to every benchmarked run.
_OVERRIDES: list[str] = []



def _pmsm_c4(duration_s: float, clock_mode: str) -> dict[str, dict[str, Any]]:
    sections = load_scenario('pmsm')
    apply_overrides(sections, sets=_OVERRIDES)
    sections['controller'].update(controller='afrc', inverse='smooth')
    sections['plant'].update(clock_mode=clock_mode, duration_s=duration_s)
    sections['run']['duration_s'] = duration_s
    return sections


def _round_trips(trips: list[dict[str, Any]]) -> dict[str, Any]:
    """The bare round trips' figures (:func:`platform_round_trip`), with what failed."""
    done = [t for t in trips if 'error' not in t]
    out: dict[str, Any] = {k: spread([t[k] for t in done if t[k] is not None])
                           for k in ROUND_TRIP_FIGURES}
    out['placement'] = [t.get('placement') for t in done]
    out['errors'] = [t['error'] for t in trips if 'error' in t]
    return out


def _collect(runs: list[dict[str, float]]) -> dict[str, Any]:
    keys = runs[0].keys()
    return {k: spread([r[k] for r in runs]) for k in keys}


def platform_lateness(seconds: float = 4.0, priority: int = 0,
                      busy: bool = False) -> dict[str, float]:
    """Baseline without ROS or physics: a bare 2 kHz Python sleep loop's tick lateness.

    The same wait as the plant's tick thread (sleep to 150 us before the deadline, then yield),
    so the realtime figures can be read against what this host gives any 2 kHz loop: where
    this baseline is already late, no design of the nodes can be on time. ``busy`` spins on the
    clock without ever sleeping: late ticks then mean the whole (virtual) CPU was taken away.
    """
    result: dict[str, float] = {}

    def loop() -> None:
        if priority:
            set_realtime_priority(priority)
        period, start = 500_000, time.monotonic_ns()
        late = []
        for k in range(1, int(seconds * 2000)):
            deadline = start + k * period
            if busy:
                while (now := time.monotonic_ns()) < deadline:
                    pass
            else:
                now = wait_until(deadline, 150_000)
            late.append(now - deadline)
        a = np.array(late) / 1e3
        result.update(p50_us=float(np.percentile(a, 50)), p99_us=float(np.percentile(a, 99)),
                      max_us=float(a.max()), over_1ms_ratio=float(np.mean(a > 1000.0)))

    t = threading.Thread(target=loop)  # a thread, so a FIFO priority stays with it
    t.start()
    t.join()
    return result


def bench_realtime(duration_s: float = 30.0, repeats: int = 3,
                   hog_repeats: int = 1) -> dict[str, Any]:
    """Realtime figures through dz-run's composition, recorded, as a user runs it (see the
    module docstring): medians and spread over ``repeats``, the platform baselines measured in
    the same run, the RMSE beside the lockstep RMSE of the same scenario, and ``hog_repeats``
    runs beside a one-core CPU hog, which must hold or fault, never diverge."""
    baseline, busy, trips, link_trips, runs, hogged = [], [], [], [], [], []
    lockstep = run_scenario('pmsm', _pmsm_c4(duration_s, 'lockstep')).summary['tracking_rmse']
    with tempfile.TemporaryDirectory(prefix='dz-bench-') as tmp:
        for _ in range(repeats):
            baseline.append(platform_lateness())
            busy.append(platform_lateness(busy=True))
            trips.append(platform_round_trip())
            link_trips.append(platform_round_trip(transport='link'))
            runs.append(realtime_once(_pmsm_c4(duration_s, 'realtime'), Path(tmp)))
        for _ in range(hog_repeats):
            hogged.append(realtime_once(_pmsm_c4(duration_s, 'realtime'), Path(tmp), hog=True))
    done = [r for r in runs if 'on_time_ratio' in r]
    out: dict[str, Any] = {k: spread([r[k] for r in done if r[k] is not None])
                           for k in REALTIME_FIGURES} if done else {}
    if done:
        out['tracking_rmse'] = spread([r['tracking_rmse'] for r in done])
        out['rmse_ratio_to_lockstep'] = spread([r['tracking_rmse'] / lockstep for r in done])
        out['cpu_percent'] = {n: spread([r['cpu_percent'][n] for r in done
                                         if r['cpu_percent'].get(n) is not None])
                              for n in ('plant', 'controller', 'run')}
        out['cpu_percent']['plant_plus_controller'] = spread(
            [u for r in done if (u := loop_cpu_percent(r['cpu_percent'])) is not None])
        out['rss_growth_mb'] = {n: spread([r['rss_growth_mb'][n] for r in done
                                           if r['rss_growth_mb'].get(n) is not None] or [0.0])
                                for n in ('plant', 'controller')}
    out['lockstep_tracking_rmse'] = lockstep
    out['outcomes'] = [r['outcome'] for r in runs]
    # Why a run did not hold (a quiet-host run that faulted left no trace of its message).
    out['faults'] = [r.get('fault') for r in runs]
    out['bag_consistent'] = [r.get('bag_consistent') for r in runs]
    # With what the check subtracts, so that a run found inconsistent can be checked by hand.
    out['bag_counts'] = [r.get('bag_counts') for r in runs]
    out['under_cpu_hog'] = [{k: r.get(k) for k in ('outcome', 'fault', 'on_time_ratio',
                                                   'tracking_rmse', 'bag_consistent',
                                                   'bag_counts', 'missed', 'torque_off_events')
                             if k in r} for r in hogged]
    out['platform_baseline'] = _collect(baseline)
    out['platform_baseline_busy_wait'] = _collect(busy)
    out['platform_baseline_round_trip'] = _round_trips(trips)
    # The same bare round trip over the loop link's pipes: the realtime runs' own transport
    # unless the scenario sets run.loop_link: false (then the DDS one above is theirs).
    out['platform_baseline_round_trip_link'] = _round_trips(link_trips)
    out['duration_s'] = duration_s
    return out


def _stream_hash(samples: dict[str, list[float]]) -> str:
    h = hashlib.sha256()
    for key in sorted(samples):
        h.update(key.encode())
        h.update(np.asarray(samples[key], dtype=np.float64).tobytes())
    return h.hexdigest()


def bench_lockstep(duration_s: float = 10.0, repeats: int = 3) -> dict[str, Any]:
    """Lockstep steps/s through DDS in one process, and the determinism check.

    The run and the plant against a trivial responder alternate (a pair per repeat, so both
    see the same host), each after ``gc.collect()``: a finished run's participant otherwise
    lingers until the cyclic collector runs, its readers still matched, and every later run
    delivers each message to it too (seen in the live section: five runs in one process fell
    from 9,971 to 1,712 steps/s; here the trivial responder run after three lockstep runs gave
    3,264 steps/s in one session and 12,810 in another).
    """
    rates: list[float] = []
    hashes: list[str] = []
    trivial_rates: list[float] = []
    for _ in range(repeats):
        gc.collect()
        result = run_scenario('pmsm', _pmsm_c4(duration_s, 'lockstep'))
        rates.append(result.summary['steps_per_s'])
        hashes.append(_stream_hash(result.samples))
        del result
        gc.collect()
        trivial_rates.append(lockstep_trivial_once(duration_s / 2))
    steps = spread(rates)
    trivial = spread(trivial_rates)
    ratios = spread([r / t for r, t in zip(rates, trivial_rates)])
    return {'steps_per_s': steps, 'ratio_to_trivial_responder': ratios,
            'ratio_target': 0.85, 'ratio_met': ratios['median'] >= 0.85,
            'realtime_factor': {k: (v / 2000.0 if k != 'n' else v) for k, v in steps.items()},
            'deterministic': len(set(hashes)) == 1, 'stream_sha256': hashes[0],
            'duration_s': duration_s, 'plant_with_trivial_responder_steps_per_s': trivial}


def _offline_write_rate(n: int = 60000) -> float:
    store = get_typestore(Stores.ROS2_JAZZY)
    JS = store.types['sensor_msgs/msg/JointState']
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    data = store.serialize_cdr(JS(header=Header(stamp=Time(sec=0, nanosec=0), frame_id=''),
                                  name=['motor'], position=np.zeros(1), velocity=np.zeros(1),
                                  effort=np.zeros(1)), JS.__msgtype__)
    with tempfile.TemporaryDirectory() as tmp, BagWriter(Path(tmp) / 'w') as bag:
        ids = [bag.add_topic(f'/t{i}', JS.__msgtype__) for i in range(3)]
        t0 = time.perf_counter()
        for k in range(n // 3):
            for i in ids:
                bag.write(i, k * 500_000, data)
        return n / (time.perf_counter() - t0)


def bench_recording(rates_hz: Sequence[float] = (2000.0, 3000.0, 4000.0, 5000.0),
                    seconds: float = 5.0, repeats: int = 3) -> dict[str, Any]:
    """Highest offered total rate the recorder sustains with zero loss, and offline writes."""
    per_rate: dict[str, Any] = {}
    sustained: list[float] = []
    lost_at_2k: list[int] = []
    with tempfile.TemporaryDirectory(prefix='dz-bench-rec-') as tmp:
        for _ in range(repeats):
            best = 0.0
            for rate in rates_hz:
                sent, got = recording_once(rate, seconds, Path(tmp))
                per_rate.setdefault(f'{3 * rate:.0f}', []).append(sent - got)
                if rate == rates_hz[0]:
                    lost_at_2k.append(sent - got)
                if got == sent:
                    best = 3 * rate
                else:
                    break
            sustained.append(best)
    return {'sustained_msgs_per_s': spread(sustained),
            'lost': {'offered_msgs_per_s': 3 * rates_hz[0], **spread(lost_at_2k)},
            'lost_by_offered_rate': per_rate,
            'offline_msgs_per_s': spread([_offline_write_rate() for _ in range(repeats)])}


def _fmt(v: Any) -> str:
    if isinstance(v, dict) and 'median' in v:
        return f'{v["median"]:.4g} [{v["min"]:.4g}, {v["max"]:.4g}]'
    return str(v)


def _print_table(results: dict[str, Any]) -> None:
    print(f'{"figure":<45} median [min, max] over repeats')
    for section, figures in results.items():
        if not isinstance(figures, dict):
            continue
        for key, value in figures.items():
            if isinstance(value, dict) and 'median' not in value:
                for sub, v in value.items():
                    print(f'{section}.{key}.{sub:<{max(1, 44 - len(section) - len(key))}} {_fmt(v)}')
            else:
                print(f'{section + "." + key:<45} {_fmt(value)}')


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``dz-bench``; returns the exit code (:mod:`dz_plant.errors`)."""
    p = argparse.ArgumentParser(prog='dz-bench', description=__doc__.split('\n\n')[0])
    p.add_argument('--json', metavar='PATH', help='write all figures as JSON (atomically)')
    p.add_argument('--force', action='store_true', help='replace an existing --json file')
    p.add_argument('--repeats', type=int, default=3, help='runs per figure (median reported)')
    p.add_argument('--realtime-s', type=float, default=30.0, help='wall seconds per realtime run')
    p.add_argument('--hog-repeats', type=int, default=1,
                   help='realtime runs beside a one-core CPU hog (hold or fault, never diverge)')
    p.add_argument('--lockstep-s', type=float, default=10.0, help='sim seconds per lockstep run')
    p.add_argument('--only', action='append',
                   choices=('realtime', 'lockstep', 'offline', 'recording', 'live'),
                   help='run only these sections (repeatable)')
    p.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                   help='override a parameter of the benchmarked runs (repeatable)')
    args = p.parse_args(argv)
    if args.json:
        try:
            check_writable(args.json, overwrite=args.force)
        except DzServoError as err:
            return report_error('dz-bench', err)
    _OVERRIDES.extend(args.set)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    sections = args.only or ['offline', 'lockstep', 'recording', 'realtime', 'live']
    results: dict[str, Any] = {'machine': {'cpus': os.cpu_count(),
                                           'loadavg_start': os.getloadavg()}}
    t0 = time.monotonic()
    bar = Progress(len(sections), '[dz-bench]', unit='section', every_s=0.0)
    try:
        for name in sections:
            t = time.monotonic()
            bar.say(f'{name} ...')
            if name == 'realtime':
                results['realtime'] = bench_realtime(args.realtime_s, args.repeats,
                                                     args.hog_repeats)
                results['memory'] = {'rss_growth_mb': results['realtime'].pop('rss_growth_mb', {}),
                                     'over_s': args.realtime_s,
                                     'note': 'growth between 20% and the end of each realtime run; '
                                             'the 10-minute figure is `make soak`'}
            elif name == 'lockstep':
                results['lockstep'] = bench_lockstep(args.lockstep_s, args.repeats)
            elif name == 'offline':
                single = bench_single_run(repeats=args.repeats)
                batch = bench_batch(ns=(1, 100, 1000), repeats=args.repeats)
                per_sample = bench_per_sample(repeats=args.repeats)
                scaling = bench_thread_scaling(repeats=args.repeats)
                python_law = bench_python_controller(repeats=args.repeats)
                results['offline'] = {
                    'single_run_realtime_factor': single.pop('single_run_realtime_factor'),
                    'per_sample_us': per_sample.pop('per_sample_us'),
                    'batch_run_seconds_per_s': batch.pop('batch_run_seconds_per_s'),
                    'batch_thread_scaling': scaling.pop('batch_thread_scaling'),
                    'batch_by_n': batch.pop('batch_by_n'),
                    'single_run': single, 'batch': batch, 'per_sample': per_sample,
                    'thread_scaling': scaling,  # targets, met, the parts
                    'python_controller_realtime_factor':
                        python_law['python_controller_realtime_factor'],
                }
                results['startup'] = bench_startup(repeats=args.repeats)
                results['dask'] = bench_dask(n=200, workers=2, duration_s=1.0,
                                             repeats=args.repeats)['dask']
            elif name == 'recording':
                results['recording'] = bench_recording(repeats=args.repeats)
            elif name == 'live':  # lockstep with and without dz-live (tools/bench/live.py)
                results['live'] = bench_live(lambda: _pmsm_c4(args.lockstep_s, 'lockstep'),
                                             lambda: _pmsm_c4(RUN_SIM_S, 'lockstep'),
                                             args.repeats)
                # And the realtime on-time ratio with and without it: --repeats pairs of runs
                # of at most 10 s. Two pairs were too few: on session 10's host, which held the
                # loop, the ratio of 10 s runs spread 0.9973-0.9986 without any view, so one
                # pair's difference is as likely noise as the view's cost.
                rt_s = min(args.realtime_s, 10.0)
                results['live']['realtime'] = bench_live_realtime(
                    lambda: _pmsm_c4(rt_s, 'realtime'), max(args.repeats, 2))
            bar.update(note=f'{name}: {time.monotonic() - t:.1f} s')
    except (DzServoError, OSError) as err:
        return report_error('dz-bench', err)
    except Exception as err:  # noqa: BLE001 - a bench bug: said in one line, exit 1, no traceback
        # (a None CPU figure once crashed a realtime section with a traceback).
        return report_error('dz-bench', err)
    finally:
        bar.close()
    results['machine']['loadavg_end'] = os.getloadavg()
    results['machine']['total_s'] = time.monotonic() - t0
    _print_table(results)
    if args.json:
        try:
            write_json_atomic(args.json, results, overwrite=args.force)
        except (DzServoError, OSError) as err:
            return report_error('dz-bench', err)
        print(f'figures: {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
