"""``dz-run [SCENARIO]``: the main job. Plant + controller closed loop through ROS 2, summary, recording.

``dz-run [SCENARIO]`` (default ``pmsm``) reads ``config/<SCENARIO>.yaml``, starts the plant and
controller nodes in this process on one executor, runs for the scenario's ``run.duration_s`` of
sim time, and prints the summary (tracking RMSE, max error, control RMSE, command total
variation, late and rejected counts). Options override the file.

One process with one executor: in lockstep the loop is a ping-pong of callbacks, and keeping
both nodes in one process removes a process hop without changing what crosses DDS (the
messages still go through the middleware, so a bag and the timing are those of the real
interfaces). A run never hangs: a node that does not come up, or a loop that stops advancing
for ``--stall-timeout`` seconds, ends the run with a clear error and exit code 1.

A file with sections for several namespaces (``config/two_axes.yaml``: ``/axis1/plant:``,
``/axis2/plant:``) runs one loop per namespace, concurrently, each recorded in its own bag
inside the run folder (:mod:`dz_control.ros.axes`); ``--namespace NS`` runs one of them.
Every summary says what ran: ``scenario``, ``scenario_file``, ``namespace``, ``controller``,
``inverse`` and ``overrides`` (:func:`dz_control.runinfo.overrides`: the effective values
that differ from the file's, ``None`` for one the run dropped).
"""
from __future__ import annotations

import argparse
import copy
import json
import math
import shutil
import signal
import sys
import tempfile
from collections.abc import Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from dz_control.config import build_control_law
from dz_control.errors import report_error
from dz_control.fileio import check_writable, write_json_atomic
from dz_control.realtime import format_realtime
from dz_control.ros.axes import AxisRun, run_axes, worst_exit_code
from dz_control.ros.commission import identify_deadzone
from dz_control.ros.compose import SUMMARY_KEYS, RunResult, run_scenario
from dz_control.ros.live.beside import DEFAULT_PORT, SharedTaps, start_beside
from dz_control.runinfo import overrides as changed_parameters
from dz_control.scenario import (
    apply_overrides,
    check_namespace,
    load_scenario,
    scenario_namespaces,
    scenario_path,
)
from dz_plant.config import build_plant
from dz_plant.errors import EXIT_CODES_HELP, DzServoError, ParameterError
from dz_plant.signals import as_error, install_stop_handlers, signals_deferred

__all__ = ['format_summary', 'main']


def _apply_overrides(sections: dict[str, dict[str, Any]], args: argparse.Namespace) -> None:
    plant = sections.setdefault('plant', {})
    run = sections.setdefault('run', {})
    if args.duration is not None:
        run['duration_s'] = args.duration
    apply_overrides(sections, controller=args.controller, inverse=args.inverse,
                    clock_mode=args.clock_mode, sets=args.set or [])
    duration = run.get('duration_s', 10.0)
    if not isinstance(duration, (int, float)) or not (math.isfinite(duration) and duration > 0):
        raise ParameterError(f'run.duration_s must be > 0, got {duration!r}')
    rate = plant.get('rate_hz', 2000.0)
    if isinstance(rate, (int, float)) and rate > 0 and duration * rate < 1:
        raise ParameterError(f'run.duration_s = {duration!r} s is less than one sample at '
                             f'plant.rate_hz = {rate!r} Hz: the run would have zero steps')
    if not (math.isfinite(args.stall_timeout) and args.stall_timeout > 0):
        raise ParameterError(f'--stall-timeout must be > 0 s, got {args.stall_timeout!r}')
    run['duration_s'] = float(duration)
    plant['duration_s'] = float(duration)


def _run_dir(out: str | None, name: str) -> Path:
    """The new run folder: ``--out DIR`` itself when DIR does not exist yet, else a new
    ``DIR/<scenario>-<UTC time>`` inside it (``--out .`` never writes ``./summary.json``);
    ``bags/<scenario>-<UTC time>`` without ``--out``."""
    stamp = datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    if not out:
        return Path('bags') / f'{name}-{stamp}'
    base = Path(out)
    if base.exists() and not base.is_dir():
        raise ParameterError(f'--out {base} is a file; give a directory')
    return base / f'{name}-{stamp}' if base.exists() else base


def format_summary(result: RunResult) -> str:
    """A small aligned table of the summary."""
    s = result.summary
    rows = [
        ('scenario', result.scenario + (f' (namespace /{s["namespace"]})'
                                        if s.get('namespace') else '')),
        ('controller + inverse', f'{s["controller"]} + {s["inverse"]}'),
        ('clock mode', s['clock_mode']),
        ('sim time (s)', f'{s["duration_s"]:g} ({s["steps"]} steps, {s["wall_s"]:.2f} s wall, '
                         f'{s["steps_per_s"] or 0:.0f} steps/s)'),
        ('tracking RMSE', f'{s["tracking_rmse"]:.4e}'),
        ('max |error|', f'{s["max_error"]:.4e}'),
        ('final |error|', f'{s["final_error"]:.4e}'),
        ('control RMSE (u)', f'{s["control_rmse"]:.4e}'),
        ('command TV (V)', f'{s["tv_command"]:.4e}'),
        ('chattering (1/s)', f'{s["chattering"]:.1f}'),
        ('late', str(s['late'])),
        ('rejected', str(s['rejected'])),
        ('foreign commands', str(s.get('foreign_commands', 0))),
        ('metrics over', s['metrics_over']),
    ]
    width = max(len(r[0]) for r in rows)
    # What failed comes first, not buried in the table.
    head = [f'DRIVE FAULT: {s["fault"]}'] if s.get('fault') else []
    if s.get('interrupted'):
        head.append(f'INTERRUPTED ({s["interrupted"]}): figures over what was measured so far')
    if s.get('rotor_locked'):
        spans = ', '.join(f'samples {r["samples"][0]}..{r["samples"][1] - 1} (t = '
                          f'{r["t_s"][0]:.3f}..{r["t_s"][1]:.3f} s)' for r in s['rotor_locked'])
        head.append(f'ROTOR LOCKED during the run: {spans}; tracking figures over the '
                    f'{s["samples"]} other samples (RMSE with them '
                    f'{s["tracking_rmse_all_samples"]:.4e})')
    if 'realtime' in s:
        head += format_realtime(s['realtime'])
    return '\n'.join(head + [f'{k:<{width}}  {v}' for k, v in rows])


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='dz-run run', description=__doc__.split('\n\n')[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='"run" may be left out (dz-run pmsm); the other subcommands: dz-run --help.\n\n'
        + EXIT_CODES_HELP)
    p.add_argument('scenario', nargs='?', default='pmsm',
                   help='scenario name in config/ (pmsm, cart_pendulum, furuta, delay_example_1, '
                        'delay_example_2) or a parameter file path')
    p.add_argument('--duration', type=float, help='sim time to run (s); overrides run.duration_s')
    p.add_argument('--clock-mode', choices=('realtime', 'lockstep'))
    p.add_argument('--controller', help='pd_gravity | pddz | backstepping | arc | afrc, an '
                   'installed plug-in or package.module:Class (docs/PLUGINS.md)')
    p.add_argument('--inverse', help='none | nonsmooth | smooth')
    p.add_argument('--set', action='append', metavar='NODE.PARAM=VALUE',
                   help='override any parameter, e.g. --set controller.k_dz=200 (repeatable)')
    p.add_argument('--json', metavar='PATH', help='write the summary as JSON (atomically)')
    p.add_argument('--out', metavar='DIR',
                   help='run folder to create (default bags/<scenario>-<UTC>); when DIR exists, a '
                        'new <scenario>-<UTC> folder inside it')
    p.add_argument('--force', action='store_true', help='replace an existing --json file')
    p.add_argument('--no-record', action='store_true', help='do not write a run directory')
    p.add_argument('--identify', action='store_true',
                   help='commission first: identify the dead-zone on the blocked rotor, then run '
                        'with the identified estimates (and once with the configured ones)')
    p.add_argument('--stall-timeout', type=float, default=10.0,
                   help='fail when the loop makes no progress for this long (s)')
    p.add_argument('--live', nargs='?', type=int, const=DEFAULT_PORT, metavar='PORT',
                   help='serve the run to Foxglove (dz-live) on ws://127.0.0.1:PORT (default '
                        f'{DEFAULT_PORT}); after the scenario: dz-run pmsm --live')
    p.add_argument('--namespace', metavar='NS',
                   help='run the one axis of the file in namespace NS (its /NS/plant: ... '
                        'sections; topics under /NS, clock /NS/clock). Default: every '
                        'namespace the file names a plant in, one loop each, concurrently '
                        '(config/two_axes.yaml: axis1 and axis2)')
    return p


def main(argv: Sequence[str]) -> int:
    """``dz-run [SCENARIO] [options]``: one closed-loop run. Returns the exit code of
    :mod:`dz_plant.errors` (0 success, 1 run failed, 2 invalid parameter, 4 drive fault,
    5 realtime not held, 130 SIGINT, 143 SIGTERM).

    SIGINT and SIGTERM stop the run cleanly: processes stopped, the bag closed (with its
    metadata.yaml), summary.json written with what was measured so far and ``interrupted``
    set, temporary folders removed, exit 130 / 143.
    """
    args = _parser().parse_args(list(argv))
    install_stop_handlers()
    id_dir: Path | None = None
    try:
        if args.json:
            check_writable(args.json, overwrite=args.force, what='--json')
        name = Path(args.scenario).stem if scenario_path(args.scenario).exists() else args.scenario
        if args.namespace is not None:
            namespace = check_namespace(args.namespace)
        else:
            axes = scenario_namespaces(args.scenario)
            if len(axes) > 1:  # one loop per namespace, each its own dz-run child
                return _run_axes(args, name, axes)
            namespace = axes[0]
        if namespace and args.live is not None:
            raise ParameterError('--live serves the root namespace only; run dz-live '
                                 f'--ros-args -r __ns:=/{namespace} beside this run instead')
        file_sections = load_scenario(args.scenario, namespace)
        sections = copy.deepcopy(file_sections)
        _apply_overrides(sections, args)
        # As dz-analyze names the run from its bag (dz_control.runinfo): the effective values
        # that differ from the file's (plant.duration_s included: dz-run sets it).
        overrides = changed_parameters(file_sections, sections)
        out_dir = None
        if not args.no_record:
            out_dir = _run_dir(args.out, name)
        identified = None
        if args.identify:
            # Written beside, not into, the run directory: the bag writer creates that one.
            id_dir = Path(tempfile.mkdtemp(prefix='dz-id-'))
            params_file = id_dir / 'identified_deadzone.yaml'
            fit = identify_deadzone(sections, params_file)
            print(f'identified dead-zone ({params_file}):')
            for key in ('m_p', 'b_p', 'm_n', 'b_n'):
                low, high = fit.ci[key]
                print(f'  {key} = {getattr(fit, key):.6g}  95% CI [{low:.6g}, {high:.6g}]  '
                      f'(configured {sections["controller"].get(f"deadzone.{key}")})')
            # The same run with the configured (true) estimates, for comparison.
            truth = run_scenario(name, copy.deepcopy(sections), stall_timeout_s=args.stall_timeout)
            if truth.failure is not None and truth.failure.exit_code in (130, 143):
                raise truth.failure  # stopped by a signal: no second run
            identified = {'configured': {k: truth.summary[k] for k in SUMMARY_KEYS},
                          'fit': {k: getattr(fit, k) for k in ('m_p', 'b_p', 'm_n', 'b_n')},
                          'ci': {k: list(v) for k, v in fit.ci.items()},
                          'r_squared': fit.r_squared, 'parameter_file': str(params_file)}
            sections['controller'].update(
                load_scenario(params_file)['controller'])
            param_files = [scenario_path(args.scenario), params_file]
        else:
            param_files = [scenario_path(args.scenario)]
        taps = SharedTaps() if args.live is not None else None
        if taps is not None:
            start_beside(args.live, args.scenario, args.set or [], taps=taps)
        result = run_scenario(name, sections, stall_timeout_s=args.stall_timeout,
                              out_dir=out_dir, record=out_dir is not None,
                              param_files=param_files, namespace=namespace, taps=taps)
        with signals_deferred():  # what was measured is written whatever arrives now
            # What ran: the file and what the command line changed in it (before --identify,
            # whose estimates are under 'identification').
            result.summary.update(scenario=name, scenario_file=str(scenario_path(args.scenario)),
                                  namespace=namespace, overrides=overrides)
            if identified is not None:
                if out_dir is not None and out_dir.is_dir():
                    shutil.copy2(params_file, out_dir / params_file.name)
                    identified['parameter_file'] = str(out_dir / params_file.name)
                result.summary['identification'] = identified
            return _report(result, args)
    except (DzServoError, OSError, KeyboardInterrupt) as err:
        return report_error('dz-run', as_error(err))
    finally:
        if id_dir is not None:
            shutil.rmtree(id_dir, ignore_errors=True)


def _report(result: RunResult, args: argparse.Namespace) -> int:
    """Print the summary, write summary.json (and ``--json``); the run's exit code."""
    print(format_summary(result))
    if 'identification' in result.summary:
        conf = result.summary['identification']['configured']
        print('tracking with configured estimates: RMSE '
              f'{conf["tracking_rmse"]:.4e}, max {conf["max_error"]:.4e}; with identified '
              f'estimates (above): RMSE {result.summary["tracking_rmse"]:.4e}')
    summary = {k: result.summary[k] for k in result.summary}
    try:
        if result.out_dir is not None:
            write_json_atomic(result.out_dir / 'summary.json', summary)
            print(f'outputs: {result.out_dir}/ (rosbag2 MCAP bag + summary.json); analyze with '
                  f'dz-analyze {result.out_dir}')
        if args.json:
            write_json_atomic(args.json, summary, overwrite=args.force)
            print(f'summary JSON: {args.json}')
    except (DzServoError, OSError) as err:
        return report_error('dz-run', err)
    if result.failure is not None:  # a fault, not held, or a signal: 4, 5, 130 or 143
        return report_error('dz-run', result.failure)
    return 0


def _axis_argv(args: argparse.Namespace, path: Path, namespace: str, run_dir: Path | None,
               summary_json: Path) -> list[str]:
    """The ``dz-run run`` command line of one axis: this one's options, in ``namespace``
    (its summary in its run folder, or in ``summary_json`` when not recording)."""
    argv = [str(path.resolve()), '--namespace', namespace,
            '--stall-timeout', repr(args.stall_timeout)]
    for flag, value in (('--duration', args.duration), ('--clock-mode', args.clock_mode),
                        ('--controller', args.controller), ('--inverse', args.inverse)):
        if value is not None:
            argv += [flag, str(value)]
    for item in args.set or []:
        argv += ['--set', item]
    return argv + (['--out', str(run_dir / namespace)] if run_dir is not None
                   else ['--no-record', '--json', str(summary_json)])


def _run_axes(args: argparse.Namespace, name: str, axes: list[str]) -> int:
    """A file with sections for several namespaces: one ``dz-run --namespace NS`` child per
    axis, concurrently (:mod:`dz_control.ros.axes`); each axis's bag and summary in
    ``<run folder>/<NS>/``, the run folder's ``summary.json`` with every axis and the overall
    exit code (the worst of the axes).

    Raises:
        ParameterError: an option several axes cannot take (realtime, ``--identify``,
            ``--live``), or an axis's parameters are invalid (checked before any axis starts).
    """
    path = scenario_path(args.scenario)
    if args.identify or args.live is not None:
        raise ParameterError(f'{path} names {len(axes)} axes ({", ".join(axes)}): --identify '
                             'and --live take one; choose it with --namespace NS')
    for ns in axes:  # every axis valid before any starts
        sections = load_scenario(path, ns)
        _apply_overrides(sections, args)
        where = f'axis {ns or "/"}: '
        try:
            cfg, _ = build_plant(sections['plant'])
            build_control_law(dict(sections.get('controller', {}), clock_mode=cfg.clock_mode,
                                   joint_prefix=cfg.joint_prefix))
        except ParameterError as err:
            raise ParameterError(where + str(err)) from None
        if cfg.clock_mode == 'realtime':
            # The measured realtime design has one plant and its controller alone on one CPU.
            raise ParameterError(f'{where}realtime runs one axis at a time (the realtime '
                                 'design gives a plant and its controller one CPU of their '
                                 'own); run each with --namespace NS, or in lockstep')
    run_dir = None if args.no_record else _run_dir(args.out, name)
    work = Path(tempfile.mkdtemp(prefix='dz-axes-'))
    try:
        if run_dir is not None:
            run_dir.mkdir(parents=True)
        logs = run_dir if run_dir is not None else work
        jsons = [run_dir / ns / 'summary.json' if run_dir is not None else work / f'{ns}.json'
                 for ns in axes]
        runs = [AxisRun(ns, _axis_argv(args, path, ns, run_dir, js), logs / f'{ns}.log', js)
                for ns, js in zip(axes, jsons)]
        print(f'{name}: {len(runs)} axes ({", ".join(axes)}), one loop each, concurrently; '
              f'their output when they end (meanwhile: {logs}/<axis>.log)', flush=True)
        codes, stopped = run_axes(runs)
        with signals_deferred():
            overall: dict[str, Any] = {'scenario': name, 'scenario_file': str(path),
                                       'axes': {}, 'exit_code': worst_exit_code(codes)}
            for run, code in zip(runs, codes):
                print(f'\n== axis {run.namespace} (exit {code}) ==\n{run.output().rstrip()}')
                try:
                    summary = json.loads(run.summary_json.read_text())
                except (OSError, ValueError):
                    summary = None   # the axis failed before its summary
                overall['axes'][run.namespace] = {
                    'exit_code': code, 'summary': summary,
                    'out_dir': str(run_dir / run.namespace) if run_dir is not None else None,
                    'log': str(run.log) if run_dir is not None else None}
            overall['overrides'] = {ns: (a['summary'] or {}).get('overrides')
                                    for ns, a in overall['axes'].items()}
            if stopped is not None:
                overall['interrupted'] = signal.Signals(stopped).name
            if run_dir is not None:
                write_json_atomic(run_dir / 'summary.json', overall)
                print(f'\noutputs: {run_dir}/ (summary.json of every axis; a bag, its '
                      'summary.json and its log per axis: '
                      + ', '.join(f'{ns}/ {ns}.log' for ns in axes) + ')')
            if args.json:
                write_json_atomic(args.json, overall, overwrite=args.force)
                print(f'summary JSON: {args.json}')
        failed = [f'{ns} exit {c}' for ns, c in zip(axes, codes) if c]
        if stopped is not None:
            name = signal.Signals(stopped).name
            print(f'dz-run: {"interrupted" if stopped == signal.SIGINT else "terminated"}: '
                  f'{name} forwarded to every axis ({", ".join(failed)})', file=sys.stderr)
        elif failed:
            print(f'dz-run: {len(failed)} of {len(axes)} axes did not succeed ('
                  f'{", ".join(failed)}); exit {overall["exit_code"]}', file=sys.stderr)
        return int(overall['exit_code'])
    finally:
        shutil.rmtree(work, ignore_errors=True)
