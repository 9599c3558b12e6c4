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
* ``offline``: the pure core without ROS (:mod:`dz_control.bench_offline`).
* ``recording``: a recorder process against three JointState topics at increasing rates: the
  highest total rate with zero loss, and the offline write rate of the bag writer.

``dz-bench --json bench.json`` writes all of it; a table is printed.
"""
from __future__ import annotations

import argparse
import hashlib
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dz_control.run import _write_params_file, run_scenario, write_json_atomic
from dz_control.scenario import apply_overrides, load_scenario

__all__ = ['bench_lockstep', 'bench_realtime', 'bench_recording', 'main', 'spread']

_CLK_TCK = os.sysconf('SC_CLK_TCK')
_PAGE = os.sysconf('SC_PAGE_SIZE')


def spread(values: Sequence[float]) -> dict[str, float]:
    """Median, min and max of repeated measurements."""
    v = [float(x) for x in values]
    return {'median': statistics.median(v), 'min': min(v), 'max': max(v), 'n': len(v)}


def _cpu_s(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _CLK_TCK


def _rss_mb(pid: int) -> float:
    return int(Path(f'/proc/{pid}/statm').read_text().split()[1]) * _PAGE / 1e6


#: ``--set NODE.PARAM=VALUE`` overrides applied to every benchmarked run.
_OVERRIDES: list[str] = []


def _pmsm_c4(duration_s: float, clock_mode: str) -> dict[str, dict[str, Any]]:
    sections = load_scenario('pmsm')
    apply_overrides(sections, sets=_OVERRIDES)
    sections['controller'].update(controller='afrc', inverse='smooth')
    sections['plant'].update(clock_mode=clock_mode, duration_s=duration_s)
    sections['run']['duration_s'] = duration_s
    return sections


def _realtime_once(duration_s: float, workdir: Path) -> dict[str, float]:
    """One realtime run: controller and plant processes; figures from the plant's final
    diagnostics, CPU and memory from /proc."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from dz_control.run import _parse_diagnostics

    sections = _pmsm_c4(duration_s, 'realtime')
    params = workdir / 'bench_params.yaml'
    _write_params_file(params, sections)
    env = dict(os.environ)
    procs = {name: subprocess.Popen([sys.executable, '-m', module, '--ros-args',
                                     '--params-file', str(params)],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
             for name, module in (('controller', 'dz_control.controller_node'),
                                  ('plant', 'dz_plant.plant_node'))}
    context = Context()
    rclpy.init(context=context, args=[])
    node = Node('bench_probe', context=context)
    final: dict[str, str] = {}

    def on_diag(msg: DiagnosticArray) -> None:
        values = _parse_diagnostics(msg)
        if values.get('final') == 'True':
            final.update(values)

    node.create_subscription(DiagnosticArray, 'diagnostics', on_diag, 100)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    cpu0 = {n: _cpu_s(p.pid) for n, p in procs.items()}
    t0 = time.monotonic()
    rss_early: dict[str, float] = {}
    rss_late: dict[str, float] = {}
    deadline = t0 + duration_s + 60.0
    try:
        while procs['plant'].poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.2)
            elapsed = time.monotonic() - t0
            if not rss_early and elapsed > 0.2 * duration_s + 5.0:
                rss_early = {n: _rss_mb(p.pid) for n, p in procs.items()}
            if procs['plant'].poll() is None:
                rss_late = {n: _rss_mb(p.pid) for n, p in procs.items()}
                cpu1 = {n: _cpu_s(p.pid) for n, p in procs.items()}
                wall = elapsed
        end = time.monotonic() + 3.0
        while not final and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    if not final:
        raise RuntimeError('the plant published no final diagnostics (did it start?)')
    ticks = int(final['ticks'])
    missed = int(final['missed_commands'])
    out = {
        'rate_hz': float(final['rate_hz']),
        'jitter_p50_us': float(final['jitter_p50_us']),
        'jitter_p99_us': float(final['jitter_p99_us']),
        'jitter_max_us': float(final['jitter_max_us']),
        'latency_p50_us': float(final['latency_p50_us']),
        'latency_p99_us': float(final['latency_p99_us']),
        'on_time_ratio': 1.0 - missed / ticks if ticks else float('nan'),
        'late_ticks': float(final['late_ticks']),
    }
    for n in procs:
        out[f'cpu_percent_{n}'] = 100.0 * (cpu1[n] - cpu0[n]) / wall
        if rss_early:
            out[f'rss_growth_mb_{n}'] = rss_late[n] - rss_early[n]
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
    import threading
    result: dict[str, float] = {}

    def loop() -> None:
        if priority:
            from dz_plant.rt import set_realtime_priority
            set_realtime_priority(priority)
        period, start = 500_000, time.monotonic_ns()
        late = []
        for k in range(1, int(seconds * 2000)):
            deadline = start + k * period
            now = time.monotonic_ns()
            if not busy and deadline - now > 150_000:
                time.sleep((deadline - now - 150_000) / 1e9)
            while (now := time.monotonic_ns()) < deadline:
                if not busy:
                    time.sleep(0)
            late.append(now - deadline)
        a = np.array(late) / 1e3
        result.update(p50_us=float(np.percentile(a, 50)), p99_us=float(np.percentile(a, 99)),
                      max_us=float(a.max()), over_1ms_ratio=float(np.mean(a > 1000.0)))

    t = threading.Thread(target=loop)  # a thread, so a FIFO priority stays with it
    t.start()
    t.join()
    return result


def bench_realtime(duration_s: float = 30.0, repeats: int = 3) -> dict[str, Any]:
    """Realtime figures (see the module docstring), median and spread over ``repeats``."""
    baseline, busy = [], []
    with tempfile.TemporaryDirectory(prefix='dz-bench-') as tmp:
        runs = []
        for _ in range(repeats):
            baseline.append(platform_lateness())
            busy.append(platform_lateness(busy=True))
            runs.append(_realtime_once(duration_s, Path(tmp)))
    out = _collect(runs)
    out['platform_baseline'] = _collect(baseline)
    out['platform_baseline_busy_wait'] = _collect(busy)
    cpu = {n: out.pop(f'cpu_percent_{n}') for n in ('plant', 'controller')}
    out['cpu_percent'] = cpu
    rss = {n: out.pop(f'rss_growth_mb_{n}') for n in ('plant', 'controller')
           if f'rss_growth_mb_{n}' in out}
    out['rss_growth_mb'] = rss
    out['duration_s'] = duration_s
    return out


def _stream_hash(samples: dict[str, list[float]]) -> str:
    h = hashlib.sha256()
    for key in sorted(samples):
        h.update(key.encode())
        h.update(np.asarray(samples[key], dtype=np.float64).tobytes())
    return h.hexdigest()


def _lockstep_trivial_once(duration_s: float) -> float:
    """Steps/s of the lockstep plant alone: a responder answering every state with 0.2 V."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from dz_control.loop import DirectSpinner, hot_subscriptions
    from dz_plant.plant_node import STATE_QOS, PlantNode

    context = Context()
    rclpy.init(context=context, args=[])
    plant = PlantNode(parameter_overrides={'clock_mode': 'lockstep', 'duration_s': duration_s},
                      context=context)
    responder = Node('bench_responder', context=context)
    try:
        pub = responder.create_publisher(JointState, 'drive/command', STATE_QOS)
        cmd = JointState(name=[plant.actuated_name], effort=[0.2])

        def answer(msg: JointState) -> None:
            cmd.header.stamp = msg.header.stamp
            pub.publish(cmd)

        responder.create_subscription(JointState, 'joint_states', answer, STATE_QOS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(plant)
        executor.add_node(responder)
        spinner = DirectSpinner(executor, hot_subscriptions([plant, responder],
                                                            ('joint_states', 'drive/command')))
        spinner.spin_until(lambda: plant.sim.step_index > 0)
        t0, k0 = time.perf_counter(), plant.sim.step_index
        spinner.spin_until(plant.finished.done)
        return (plant.sim.step_index - k0) / (time.perf_counter() - t0)
    finally:
        plant.destroy_node()
        responder.destroy_node()
        rclpy.try_shutdown(context=context)


def bench_lockstep(duration_s: float = 10.0, repeats: int = 3) -> dict[str, Any]:
    """Lockstep steps/s through DDS in one process, and the determinism check."""
    rates: list[float] = []
    hashes: list[str] = []
    for _ in range(repeats):
        result = run_scenario('pmsm', _pmsm_c4(duration_s, 'lockstep'))
        rates.append(result.summary['steps_per_s'])
        hashes.append(_stream_hash(result.samples))
    steps = spread(rates)
    trivial = spread([_lockstep_trivial_once(duration_s / 2) for _ in range(repeats)])
    return {'steps_per_s': steps,
            'realtime_factor': {k: (v / 2000.0 if k != 'n' else v) for k, v in steps.items()},
            'deterministic': len(set(hashes)) == 1, 'stream_sha256': hashes[0],
            'duration_s': duration_s, 'plant_with_trivial_responder_steps_per_s': trivial}


def _publish_at(rate_hz: float, seconds: float, publish: Callable[[int], None]) -> None:
    start = time.perf_counter()
    for k in range(int(rate_hz * seconds)):
        target = start + k / rate_hz
        while (now := time.perf_counter()) < target:
            if target - now > 3e-4:
                time.sleep(target - now - 2e-4)
        publish(k)


def _recording_once(rate_hz: float, seconds: float, workdir: Path) -> tuple[int, int]:
    """Offer three JointState topics at ``rate_hz`` each to a recorder process; (sent, got)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from dz_control.bag import BagReader
    from dz_plant.plant_node import STATE_QOS
    from dz_plant.ros_params import ns_to_stamp

    bag = workdir / f'rec-{rate_hz:.0f}-{time.monotonic_ns()}'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'dz_control.record_node', '--ros-args',
         '-p', f'output_dir:={bag.parent}', '-p', f'bag_name:={bag.name}',
         '-p', f'rate_hz:={rate_hz}',
         '-p', 'topics:=[joint_states, drive/command, controller/analysis]'],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    context = Context()
    rclpy.init(context=context, args=[])
    node = Node('bench_publisher', context=context)
    topics = ('joint_states', 'drive/command', 'controller/analysis')
    pubs = [node.create_publisher(JointState, t, STATE_QOS) for t in topics]
    try:
        deadline = time.monotonic() + 30.0
        while any(p.get_subscription_count() == 0 for p in pubs):
            if time.monotonic() > deadline:
                raise RuntimeError('the recorder never subscribed')
            time.sleep(0.05)
        msgs = [JointState(name=['motor'], position=[0.1], velocity=[0.2], effort=[0.3]),
                JointState(name=['motor'], effort=[0.05]),
                JointState(name=[f's{i}' for i in range(12)], position=[0.1] * 12)]
        period_ns = round(1e9 / rate_hz)

        def publish(k: int) -> None:
            for pub, msg in zip(pubs, msgs):
                ns_to_stamp(k * period_ns, msg.header.stamp)
                pub.publish(msg)

        _publish_at(rate_hz, seconds, publish)
        for pub in pubs:
            from rclpy.duration import Duration
            pub.wait_for_all_acked(Duration(seconds=5))
        time.sleep(0.5)
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    got = sum(1 for _ in BagReader(bag).messages())
    return 3 * int(rate_hz * seconds), got


def _offline_write_rate(n: int = 60000) -> float:
    from rosbags.typesys import Stores, get_typestore

    from dz_control.bag import BagWriter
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
                sent, got = _recording_once(rate, seconds, Path(tmp))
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
    """Entry point of ``dz-bench``."""
    p = argparse.ArgumentParser(prog='dz-bench', description=__doc__.split('\n\n')[0])
    p.add_argument('--json', metavar='PATH', help='write all figures as JSON (atomically)')
    p.add_argument('--repeats', type=int, default=3, help='runs per figure (median reported)')
    p.add_argument('--realtime-s', type=float, default=30.0, help='wall seconds per realtime run')
    p.add_argument('--lockstep-s', type=float, default=10.0, help='sim seconds per lockstep run')
    p.add_argument('--only', action='append',
                   choices=('realtime', 'lockstep', 'offline', 'recording'),
                   help='run only these sections (repeatable)')
    p.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                   help='override a parameter of the benchmarked runs (repeatable)')
    args = p.parse_args(argv)
    _OVERRIDES.extend(args.set)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    sections = args.only or ['offline', 'lockstep', 'recording', 'realtime']
    results: dict[str, Any] = {'machine': {'cpus': os.cpu_count(),
                                           'loadavg_start': os.getloadavg()}}
    t0 = time.monotonic()
    for name in sections:
        t = time.monotonic()
        print(f'[dz-bench] {name} ...', file=sys.stderr, flush=True)
        if name == 'realtime':
            results['realtime'] = bench_realtime(args.realtime_s, args.repeats)
            results['memory'] = {'rss_growth_mb': results['realtime'].pop('rss_growth_mb'),
                                 'over_s': args.realtime_s,
                                 'note': 'growth between 20% and the end of each realtime run; '
                                         'the 10-minute figure is `make soak`'}
        elif name == 'lockstep':
            results['lockstep'] = bench_lockstep(args.lockstep_s, args.repeats)
        elif name == 'offline':
            from dz_control.bench_offline import bench_batch, bench_single_run
            single = bench_single_run(repeats=args.repeats)
            batch = bench_batch(repeats=args.repeats)
            results['offline'] = {
                'single_run_realtime_factor': single.pop('single_run_realtime_factor'),
                'batch_run_seconds_per_s': batch.pop('batch_run_seconds_per_s'),
                'batch_by_n': batch.pop('batch_by_n'),
                'single_run': single, 'batch': batch,  # targets, met, wall times
            }
        elif name == 'recording':
            results['recording'] = bench_recording(repeats=args.repeats)
        print(f'[dz-bench] {name}: {time.monotonic() - t:.1f} s', file=sys.stderr, flush=True)
    results['machine']['loadavg_end'] = os.getloadavg()
    results['machine']['total_s'] = time.monotonic() - t0
    _print_table(results)
    if args.json:
        write_json_atomic(args.json, results)
        print(f'figures: {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
