"""``dz-run reproduce [--out DIR]``: the three papers' experiments, one command, one report.

:func:`reproduce` runs the lockstep cases and the identification through the nodes, the offline
work (:func:`~dz_control.tools.reproduce.robustness.offline_work`) in a spawned worker process
meanwhile, then writes the figures, ``REPORT.md`` and ``results.json`` (its ``runs`` says what each case
ran: scenario, controller, inverse, overrides, units); :func:`main` is the command line. What the report contains: :mod:`dz_control.tools.reproduce`.
"""
from __future__ import annotations

import argparse
import math
import multiprocessing
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from dz_control.errors import DzControlError, OutputExistsError, RunError
from dz_control.fileio import write_json_atomic
from dz_control.progress import Progress
from dz_control.ros.commission import identify_deadzone
from dz_control.runinfo import info_from_sections
from dz_control.scenario import load_scenario
from dz_control.tools.reproduce.cases import CASES, ESTIMATES, IDENTIFIED, Case, case_sections
from dz_control.tools.reproduce.figures import plot_curves, run_figures
from dz_control.tools.reproduce.lockstep import run_case
from dz_control.tools.reproduce.measures import analysis_window
from dz_control.tools.reproduce.report import format_tables, write_report
from dz_control.tools.reproduce.robustness import check_offline, offline_work
from dz_plant.errors import ParameterError

__all__ = ['main', 'reproduce']


def _clean(x: Any) -> Any:
    """``x`` as plain JSON values: NumPy scalars converted, tuples as lists, NaN/inf as None."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _strip_walls(x: Any) -> Any:
    """Drop wall-clock figures, so ``results.json`` is the same on every run."""
    if isinstance(x, dict):
        return {k: _strip_walls(v) for k, v in x.items() if k != 'wall_s'}
    return x


def reproduce(out: Path, bag_dir: Path, *, log: Callable[[str], None] = print,
              parallel: bool = True, force: bool = False) -> dict[str, Any]:
    """Run everything, write ``out/REPORT.md``, ``out/results.json`` and the figures.

    Args:
        out: Report directory (created; its old PNGs are replaced).
        bag_dir: Where the bags go (must not exist).
        log: Progress printer.
        parallel: Run the offline work
            (:func:`~dz_control.tools.reproduce.robustness.offline_work`) in a worker process
            while the lockstep runs go.
        force: Replace a previous report in ``out`` (REPORT.md, results.json, PNGs); without
            it a previous report is an :class:`~dz_control.errors.OutputExistsError`.

    Returns:
        ``results.json``'s content.
    """
    t_start = time.monotonic()
    old = [p.name for p in (out / 'REPORT.md', out / 'results.json') if p.exists()]
    if old and not force:
        raise OutputExistsError(f'{out} holds a report ({", ".join(old)}); use --force to '
                                'replace it')
    if bag_dir.exists():
        raise ParameterError(f'bag directory {bag_dir} already exists: give a new one')
    bag_dir.mkdir(parents=True)
    out.mkdir(parents=True, exist_ok=True)
    pool: ProcessPoolExecutor | None = None
    future: Future[dict[str, Any]] | None = None
    if parallel:
        # spawn, not fork: this process is about to start DDS threads.
        pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context('spawn'))
        future = pool.submit(offline_work)
    try:
        results: dict[str, Any] = {'table1': {}, 'table2': {}, 'pmsm': {}}
        extra: dict[str, Any] = {}
        runs: dict[str, Any] = {}
        t_ros = time.monotonic()
        identities = {case.name: _identity(case) for case in CASES}
        for case in CASES:
            fig = run_case(case, bag_dir / case.name)
            runs[case.name] = fig['run']
            extra[case.name] = fig['extra']
            if case.label:
                results[case.group][case.label] = fig['main']
            else:
                results[case.group] = fig['main']
            log(f'  {case.name:<18} {fig["wall_s"]:5.1f} s  {_short(fig["main"])}')
        ros_s = time.monotonic() - t_ros
        # Commissioning: identify the dead-zone on the blocked rotor, then C4 with the fit.
        t_id = time.monotonic()
        sections = case_sections(IDENTIFIED)
        params_file = bag_dir / 'identified_deadzone.yaml'
        fit = identify_deadzone(sections, params_file)
        identify_s = time.monotonic() - t_id
        truth = {k: float(sections['plant'][f'deadzone.{k}']) for k in ESTIMATES}
        sections['controller'].update(load_scenario(params_file)['controller'])
        ident = {'fit': {k: float(getattr(fit, k)) for k in ESTIMATES},
                 'ci': {k: [float(x) for x in fit.ci[k]] for k in ESTIMATES},
                 'truth': truth, 'r_squared': float(fit.r_squared), 'wall_s': identify_s}
        log(f'  identification     {identify_s:5.1f} s  '
            + ', '.join(f'{k} = {v:.5g}' for k, v in ident['fit'].items()))
        t_c4 = time.monotonic()
        identities[IDENTIFIED.name] = _identity(IDENTIFIED, sections)
        fig = run_case(IDENTIFIED, bag_dir / IDENTIFIED.name, sections=sections,
                       param_files=[params_file])
        ros_s += time.monotonic() - t_c4
        runs[IDENTIFIED.name] = fig['run']
        results['pmsm']['C4_identified'] = fig['main']
        extra[IDENTIFIED.name] = fig['extra']
        log(f'  {IDENTIFIED.name:<18} {fig["wall_s"]:5.1f} s  {_short(fig["main"])}')
        t_fig = time.monotonic()
        for old in out.glob('*.png'):
            old.unlink()
        figs = {
            key: run_figures([runs[f'{key}_PD'], runs[f'{key}_PDDZ']], key, out)
            for key in ('table1', 'table2')}
        for key in ('delay_example_1', 'delay_example_2'):
            figs[key] = run_figures([runs[key]], key, out)
        figs['pmsm'] = run_figures([runs['pmsm_C2'], runs['pmsm_C4']], 'pmsm', out,
                                   drop=('pmsm_C2_estimates.png',))
        figures_s = time.monotonic() - t_fig
        t_wait = time.monotonic()
        offline = future.result() if future is not None else offline_work()
        log(f'  offline (batch)    {offline["wall_s"]:5.1f} s  (waited '
            f'{time.monotonic() - t_wait:.1f} s for it)')
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    for key, off in offline['delay'].items():
        run = runs[key]
        check_offline(off, run.position[analysis_window(run, 10.0)[1]])
        extra[f'{key}_offline'] = off
    rob = offline['robustness']
    t_fig = time.monotonic()
    plot_curves(rob, offline['delay'], out)
    figures_s += time.monotonic() - t_fig
    results['robustness'] = _strip_walls(rob)
    results['runs'] = identities
    order = ('table1', 'table2', 'delay_example_1', 'delay_example_2', 'pmsm', 'robustness',
             'runs')
    results = _clean({k: results[k] for k in order})
    timing = {'total_s': time.monotonic() - t_start, 'ros_s': ros_s, 'identify_s': identify_s,
              'offline_s': offline['wall_s'], 'figures_s': figures_s}
    write_report(out, results, _clean(extra), ident, figs, timing, bag_dir)
    write_json_atomic(out / 'results.json', results, overwrite=True)
    return results


def _identity(case: Case, sections: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """What ``case`` runs (``results.json`` ``runs``): its scenario, model, controller,
    inverse, the overrides of the scenario file (the case's controller and inverse, the
    duration; for C4 identified the fitted estimates), tracked joint and units."""
    effective = case_sections(case) if sections is None else sections
    return info_from_sections(case.scenario, load_scenario(case.scenario),
                              effective).identity()


def _short(main: Mapping[str, float]) -> str:
    """One progress line's figures: ``name value`` pairs, 4 significant digits."""
    return ', '.join(f'{k} {v:.4g}' for k, v in main.items())


def _parser() -> argparse.ArgumentParser:
    """The options of ``dz-run reproduce``."""
    p = argparse.ArgumentParser(prog='dz-run reproduce', description=__doc__.split('\n\n')[0])
    p.add_argument('--out', type=Path, default=Path('docs/reproduction'),
                   help='report directory (REPORT.md, results.json, PNGs); docs/reproduction')
    p.add_argument('--bags', type=Path, default=None,
                   help='bag directory, must not exist (default bags/reproduce-<UTC>)')
    p.add_argument('--serial', action='store_true',
                   help='run the robustness sweep after the lockstep runs, not in parallel')
    p.add_argument('--force', action='store_true',
                   help='replace a previous report in --out (REPORT.md, results.json, PNGs)')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``dz-run reproduce`` (arguments after ``reproduce``). Returns the exit code."""
    args = _parser().parse_args(argv)
    stamp = datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    bag_dir = args.bags if args.bags is not None else Path('bags') / f'reproduce-{stamp}'
    t0 = time.monotonic()
    print(f'dz-run reproduce: report in {args.out}/, bags in {bag_dir}/')
    # One step per lockstep case, the identification, the identified case and the offline
    # sweep: a bar on a terminal, one line per step otherwise (dz_control.progress).
    bar = Progress(len(CASES) + 3, 'dz-run reproduce', unit='step', every_s=0.0,
                   stream=sys.stdout)
    try:
        results = reproduce(args.out, bag_dir, parallel=not args.serial, force=args.force,
                            log=lambda line: bar.update(note=line.strip()))
    except ParameterError as err:
        print(f'dz-run reproduce: invalid parameter: {err}', file=sys.stderr)
        return 2
    except RunError as err:
        print(f'dz-run reproduce: run failed: {err}', file=sys.stderr)
        return 1
    except (DzControlError, OSError) as err:
        print(f'dz-run reproduce: {type(err).__name__}: {err}', file=sys.stderr)
        return 1
    finally:
        bar.close()
    print(format_tables(results))
    print(f'wrote {args.out / "REPORT.md"}, {args.out / "results.json"} and figures')
    print(f'reproduction took {time.monotonic() - t0:.1f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
