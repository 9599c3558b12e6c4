"""``dz-analyze BAG [BAG ...]``: run metrics side by side, JSON, CSV, figures, replay.

Examples::

    dz-analyze bags/pmsm-c2 bags/pmsm-c4 --markdown --json out/m.json --csv out --plot out
    dz-analyze --replay bags/pmsm-c4 --fast

A bag whose recorder was killed is read up to its last complete chunk; the table marks it
``RECOVERED`` and the problems are printed (exit code 3), so a loss is never silent.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dz_control.analysis import RunData, RunMetrics, aligned_columns, compute_metrics, load_run
from dz_control.bag import BagError, BagReader

__all__ = ['format_table', 'main', 'plot_runs', 'replay', 'write_csv']

#: (attribute, label with unit, format) of the table rows.
_ROWS = (
    ('duration_s', 'duration (s)', '.3f'), ('states', 'states', 'd'),
    ('missing_states', 'missing states', 'd'), ('commands_per_state', 'commands/state', '.4f'),
    ('tracking_rmse', 'tracking RMSE eq.27 (rad)', '.4e'),
    ('max_error', 'max |e| (rad)', '.4e'), ('final_error', 'final |e| (rad)', '.4e'),
    ('control_rmse', 'control RMSE (N m)', '.4f'), ('tv_command', 'command TV (V)', '.3f'),
    ('chattering', 'chattering (1/s)', '.1f'), ('saturation_time_s', 'saturated (s)', '.4f'),
    ('state_rate_hz', 'state rate (Hz)', '.1f'), ('jitter_std_us', 'jitter std (us)', '.1f'),
    ('jitter_p99_us', 'jitter p99 (us)', '.1f'), ('latency_p50_us', 'latency p50 (us)', '.1f'),
    ('latency_p99_us', 'latency p99 (us)', '.1f'), ('latency_max_us', 'latency max (us)', '.1f'),
    ('rejected_commands', 'rejected cmds', '.0f'), ('late_ticks', 'late ticks', '.0f'),
    ('missed_commands', 'missed cmds', '.0f'), ('stale_commands', 'stale cmds', '.0f'),
)


def _fmt(value: object, spec: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return '-'
    return format(value, spec)


def format_table(results: Sequence[RunMetrics], *, markdown: bool = False) -> str:
    """Metrics of several runs side by side, one column per bag."""
    header = ['metric'] + [m.bag + ('' if m.complete else ' (RECOVERED)') for m in results]
    rows = [[label] + [_fmt(getattr(m, attr), spec) for m in results]
            for attr, label, spec in _ROWS]
    names = sorted({k for m in results for k in m.final_estimates})
    rows += [[f'final {n}'] + [_fmt(m.final_estimates.get(n, math.nan), '.4g') for m in results]
             for n in names]
    if markdown:
        lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
        lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
        return '\n'.join(lines)
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    return '\n'.join('  '.join(c.ljust(w) if i == 0 else c.rjust(w)
                               for i, (c, w) in enumerate(zip(r, widths)))
                     for r in [header, *rows])


def write_csv(run: RunData, directory: Path) -> Path:
    """``<dir>/<bag>.csv``: the time-aligned columns of :func:`aligned_columns`."""
    directory.mkdir(parents=True, exist_ok=True)
    cols, data = aligned_columns(run)
    path = directory / f'{run.name}.csv'
    with path.open('w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(cols)
        writer.writerows(data.tolist())
    return path


def plot_runs(runs: Sequence[RunData], directory: Path) -> list[Path]:
    """PNG figures in the papers' style, one set per run plus an error comparison.

    Per run: positions with reference; tracking error; command before (u, N m) and after
    (V) the inverse; velocity-error norm; adaptive estimates (when the controller has them).
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    out: list[Path] = []
    plt.rcParams.update({'font.size': 9, 'axes.grid': True, 'grid.alpha': 0.3})

    def save(fig: object, name: str) -> None:
        path = directory / name
        fig.tight_layout()  # type: ignore[attr-defined]
        fig.savefig(path, dpi=120)  # type: ignore[attr-defined]
        plt.close(fig)  # type: ignore[arg-type]
        out.append(path)

    for run in runs:
        if not run.analysis_stamp.size:
            continue
        t0 = run.state_stamp[0] if run.state_stamp.size else run.analysis_stamp[0]
        ta = (run.analysis_stamp - t0) * 1e-9
        ts = (run.state_stamp - t0) * 1e-9
        joint = run.joint_names[0] if run.joint_names else 'joint'
        fig, axes = plt.subplots(4, 1, figsize=(7.0, 9.0), sharex=True)
        ax = axes[0]
        ax.plot(ta, run.signal('reference'), 'k--', lw=1.2, label=r'reference $x_d$')
        if run.position.size:
            ax.plot(ts, run.position[:, 0], 'C0', lw=1.0, label=f'position {joint}')
        ax.set_ylabel('position (rad)')
        ax.legend(loc='best')
        ax.set_title(run.name)
        axes[1].plot(ta, run.signal('error'), 'C3', lw=1.0, label='tracking error $e$')
        axes[1].set_ylabel('error (rad)')
        axes[1].legend(loc='best')
        ax = axes[2]
        ax.plot(ta, run.signal('effort_desired'), 'C2', lw=1.0, label='u before inverse')
        ax.set_ylabel('u (N m)')
        ax2 = ax.twinx()
        ax2.plot(ta, run.signal('voltage'), 'C1', lw=0.8, alpha=0.8, label='V after inverse')
        ax2.set_ylabel('V (V)')
        lines = ax.get_lines() + ax2.get_lines()
        ax.legend(lines, [ln.get_label() for ln in lines], loc='best')
        ax = axes[3]
        if run.velocity.size and run.signal('reference_velocity').size:
            cols, data = aligned_columns(run)
            if 'reference_velocity' in cols:
                ev = data[:, cols.index(f'velocity_{run.joint_names[0] or 0}')] - \
                    data[:, cols.index('reference_velocity')]
                ax.plot(data[:, 0], np.abs(ev), 'C4', lw=1.0,
                        label=r'$\|\dot{x} - \dot{x}_d\|$')
        ax.set_ylabel('velocity error (rad/s)')
        ax.set_xlabel('time (s)')
        ax.legend(loc='best')
        save(fig, f'{run.name}_tracking.png')

        est = [n for n in run.signal_names if n.startswith(('theta_hat', 'lambda_hat'))]
        if est:
            fig, axes = plt.subplots(len(est), 1, figsize=(7.0, 1.8 * len(est) + 0.6),
                                     sharex=True, squeeze=False)
            for ax, name in zip(axes[:, 0], est):
                ax.plot(ta, run.signal(name), lw=1.0, label=name)
                ax.set_ylabel(name)
                ax.legend(loc='best')
            axes[-1, 0].set_xlabel('time (s)')
            axes[0, 0].set_title(f'{run.name}: adaptive estimates')
            save(fig, f'{run.name}_estimates.png')

    if len(runs) > 1:
        fig, axes = plt.subplots(2, 1, figsize=(7.0, 5.5), sharex=True)
        for run in runs:
            if not run.analysis_stamp.size:
                continue
            ta = (run.analysis_stamp - run.analysis_stamp[0]) * 1e-9
            axes[0].plot(ta, run.signal('error'), lw=1.0, label=run.name)
            axes[1].plot(ta, run.signal('voltage'), lw=0.8, label=run.name)
        axes[0].set_ylabel('tracking error (rad)')
        axes[1].set_ylabel('command V (V)')
        axes[1].set_xlabel('time (s)')
        for ax in axes:
            ax.legend(loc='best')
        save(fig, 'compare.png')
    return out


def replay(path: str | Path, *, fast: bool = False, rate: float = 1.0,
           topics: Sequence[str] | None = None, args: list[str] | None = None,
           wait_s: float = 2.0) -> int:
    """Republish a bag's topics with their recorded timing (or as fast as possible).

    rclpy is imported here only, so the analysis stays usable without ROS. Messages go out in
    log-time order, raw (the recorded CDR bytes), reliable with a 1000-deep queue. Publishing
    starts once every topic has a subscriber or after ``wait_s`` (s), so that a listener
    started first does not miss the beginning.

    Returns:
        Messages published.
    """
    import importlib

    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=ReliabilityPolicy.RELIABLE)
    reader = BagReader(path)
    rclpy.init(args=args)
    node = rclpy.create_node('replay')
    pubs: dict[str, object] = {}
    sent = 0
    def publisher(topic: str, msgtype: str) -> object:
        if topic not in pubs:
            pkg, _, name = msgtype.partition('/msg/')
            cls = getattr(importlib.import_module(f'{pkg}.msg'), name)
            pubs[topic] = node.create_publisher(cls, topic, qos)
        return pubs[topic]

    try:
        for topic, msgtype in reader.report.topics.items():
            if topics is None or topic in topics:
                publisher(topic, msgtype)
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline and not all(
                p.get_subscription_count() for p in pubs.values()):  # type: ignore[attr-defined]
            time.sleep(0.02)
        start_wall = time.monotonic()
        start_log: int | None = None
        for msg in reader.messages(topics):
            pub = publisher(msg.topic, msg.msgtype)
            if not fast:
                start_log = msg.log_time if start_log is None else start_log
                due = start_wall + (msg.log_time - start_log) * 1e-9 / rate
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            pub.publish(msg.data)  # type: ignore[attr-defined]
            sent += 1
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    for problem in reader.report.problems:
        print(f'replay: {problem}', file=sys.stderr)
    return sent


def main(argv: list[str] | None = None) -> int:
    """Console script ``dz-analyze``.

    Returns:
        0 on success, 2 on an unreadable bag, 3 when a bag was recovered or incomplete.
    """
    parser = argparse.ArgumentParser(prog='dz-analyze', description=__doc__.split('\n')[0])
    parser.add_argument('bags', nargs='*', type=Path, help='bag directories (or .mcap files)')
    parser.add_argument('--markdown', action='store_true', help='print a Markdown table')
    parser.add_argument('--json', type=Path, metavar='PATH', help='write the metrics as JSON')
    parser.add_argument('--csv', type=Path, metavar='DIR', help='write time-aligned CSV files')
    parser.add_argument('--plot', type=Path, metavar='DIR', help='write PNG figures')
    parser.add_argument('--replay', type=Path, metavar='BAG', help='republish a bag')
    parser.add_argument('--fast', action='store_true', help='replay as fast as possible')
    parser.add_argument('--rate', type=float, default=1.0, help='replay speed factor')
    parser.add_argument('--topics', nargs='+', help='replay only these topics')
    ns, ros_args = parser.parse_known_args(argv)
    if ns.replay is not None:
        try:
            sent = replay(ns.replay, fast=ns.fast, rate=ns.rate, topics=ns.topics,
                          args=ros_args or None)
        except BagError as err:
            print(f'dz-analyze: {err}', file=sys.stderr)
            return 2
        print(f'replayed {sent} messages from {ns.replay}')
        return 0
    if not ns.bags:
        parser.error('give at least one BAG (or --replay BAG)')
    runs: list[RunData] = []
    try:
        for path in ns.bags:
            runs.append(load_run(path))
    except BagError as err:
        print(f'dz-analyze: {err}', file=sys.stderr)
        return 2
    results = [compute_metrics(run) for run in runs]
    print(format_table(results, markdown=ns.markdown))
    incomplete = False
    for m in results:
        for problem in m.problems:
            incomplete = True
            print(f'WARNING {m.bag}: {problem}', file=sys.stderr)
    if ns.json is not None:
        ns.json.parent.mkdir(parents=True, exist_ok=True)
        ns.json.write_text(json.dumps([m.as_dict() for m in results], indent=2))
    if ns.csv is not None:
        for run in runs:
            write_csv(run, ns.csv)
    if ns.plot is not None:
        plot_runs(runs, ns.plot)
    return 3 if incomplete else 0


if __name__ == '__main__':
    sys.exit(main())
