"""The report section of the robustness sweep: the inverse's estimates off by -20 %..+20 %.

:func:`robust_section` tabulates the grids and the Monte Carlo of
:func:`~dz_control.tools.reproduce.robustness.robustness_case` and states how each case
degrades (no paper claims robustness, so there is no verdict word).
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from dz_control.tools.reproduce.markdown import pct
from dz_control.tools.reproduce.robustness import DELTAS, GRIDS, MC_RUNS, MC_SEED

__all__ = ['robust_section']


def _g(x: Any, spec: str = '.4e') -> str:
    """``x`` formatted with ``spec``, ``-`` for a missing or non-finite value."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return '-'
    return format(x, spec)


def robust_section(rob: dict[str, Any], res: dict[str, Any], extra: Mapping[str, Any],
                   figs: Sequence[str]) -> list[str]:
    """The robustness section: grids and Monte Carlo per case, nominal check, how each degrades.

    Args:
        rob: ``results.json``'s ``robustness`` (one
            :func:`~dz_control.tools.reproduce.robustness.robustness_case` per case).
        res: ``results.json``'s content (the lockstep RMSEs, the baselines).
        extra: Supplementary figures per case name.
        figs: Figure file names to show.

    Returns:
        The Markdown lines.
    """
    base = _robust_baselines(res)
    i0 = DELTAS.index(0.0)
    lines = [
        '## Robustness: the inverse\'s dead-zone estimates off by -20 %..+20 %', '',
        '**Setup.** Offline with the batch engine (`dz_control.batch`: the same plant model, '
        'integrator, sensors, inverse and controller step functions as the nodes, vectorized '
        'over runs; the lockstep runs above are the nominal points). The plant\'s true '
        'dead-zone is unchanged; the controller\'s estimates are scaled by 1 + delta, delta in '
        f'{", ".join(f"{d:+.2f}" for d in DELTAS)}: the breakpoints b_p, b_n only (delta > 0 '
        'overcompensates, delta < 0 leaves part of the band), or the slopes m_p, m_n only '
        '(delta > 0 under-delivers the effort by 1/(1 + delta)). Then a Monte Carlo '
        f'(`dz_control.batch.sweep`) of {MC_RUNS} runs, each of the four estimates '
        f'independently * (1 + U(-0.2, 0.2)), seed {MC_SEED}. Figures as above (10 s, eq. 27); '
        'for the pendulums also the RMSE of e12 over the last second, where the dead-zone acts. '
        'Nominal check: the batch at delta = 0 against the lockstep run through the nodes, '
        'relative difference of the RMSE.', '',
        '| case | figure | ' + ' | '.join(f'{d:+.2f}' for d in DELTAS)
        + ' | MC median | MC p95 | MC max | MC diverged |',
        '|---|---|' + '---|' * (len(DELTAS) + 4)]
    checks = []
    for key, (_, _, nominal) in base.items():
        r = rob[key]
        checks.append(f'{key} {abs(r["breakpoints"]["tracking_rmse"][i0] / nominal - 1.0):.1e}')
        mc = r['monte_carlo']
        st = mc['stats']['tracking_rmse']
        for grid in GRIDS:
            mc_cells = (f'{st["median"]:.3e} | {st["p95"]:.3e} | {st["max"]:.3e} | '
                        f'{mc["diverged"]} of {mc["n"]}' if grid == 'breakpoints'
                        else ' | | | ')
            lines.append(f'| {key} | rmse, {grid} | '
                         + ' | '.join(_g(x, '.3e') for x in r[grid]['tracking_rmse'])
                         + f' | {mc_cells} |')
        for grid in GRIDS:
            if key.startswith('table'):
                lines.append(f'| {key} | rmse e12 last 1 s, {grid} | '
                             + ' | '.join(_g(x, '.2e') for x in r[grid]['rmse_x_last_1s'])
                             + ' | | | | |')
            else:
                lines.append(f'| {key} | jumps/s, {grid} | '
                             + ' | '.join(_g(x, '.1f') for x in r[grid]['jumps_per_s'])
                             + ' | | | | |')
    lines += ['', 'Batch (delta = 0) vs lockstep, relative difference of the RMSE: '
              + ', '.join(checks) + '.', '', *[f'![{f}]({f})' for f in figs], '',
              '**Verdict.** ' + _robust_verdict(rob, base, extra), '']
    return lines


def _robust_baselines(res: Mapping[str, Any]) -> dict[str, tuple[str, float, float]]:
    """Per robustness case: (uncompensated baseline, its RMSE, the case's lockstep RMSE)."""
    p = res['pmsm']
    return {'C2': ('C1 (no compensation)', p['C1']['rmse'], p['C2']['rmse']),
            'C4': ('C1 (no compensation)', p['C1']['rmse'], p['C4']['rmse']),
            'table1_PDDZ': ('PD', res['table1']['PD']['rmse_x'], res['table1']['PDDZ']['rmse_x']),
            'table2_PDDZ': ('PD', res['table2']['PD']['rmse_x'], res['table2']['PDDZ']['rmse_x'])}


def _robust_verdict(rob: Mapping[str, Any], base: Mapping[str, Any],
                    extra: Mapping[str, Any]) -> str:
    i0 = DELTAS.index(0.0)
    parts = []
    for key, (label, ref, _) in base.items():
        r = rob[key]
        grids = {g: np.asarray(r[g]['tracking_rmse'], dtype=float) for g in GRIDS}
        nominal = float(grids['breakpoints'][i0])
        worst_g, worst = max(((g, float(np.nanmax(v))) for g, v in grids.items()),
                             key=lambda x: x[1])
        i_w = int(np.nanargmax(grids[worst_g]))
        mc = r['monte_carlo']
        text = (f'{key}: worst grid point {worst_g} {DELTAS[i_w]:+.0%} at '
                f'{pct(worst, nominal)} RMSE, Monte Carlo p95 '
                f'{pct(mc["stats"]["tracking_rmse"]["p95"], nominal)}, max '
                f'{pct(mc["stats"]["tracking_rmse"]["max"], nominal)}, '
                f'{mc["diverged"]} of {mc["n"]} diverged')
        if key.startswith('table'):
            last = r['breakpoints']['rmse_x_last_1s']
            pd_last = extra[key.replace('PDDZ', 'PD')]['rmse_x_last_1s']
            text += (f'; near the equilibrium (RMSE e12 over the last second) the breakpoints '
                     f'matter: {last[0]:.1e} rad at -20 %, {last[i0]:.1e} exact, {last[-1]:.1e} '
                     f'at +20 % (PD without inverse: {pd_last:.1e}), so underestimating the band '
                     f'costs {last[0] / last[i0]:.0f}x there and overestimating it helps')
        else:
            worst_all = max(worst, mc['stats']['tracking_rmse']['max'])
            bp = r['breakpoints']
            text += (f'; every run stays {"below" if worst_all < ref else "NOT below"} the '
                     f'uncompensated {label} RMSE {ref:.2e}; overestimating the breakpoints by '
                     f'20 % changes the RMSE by {pct(bp["tracking_rmse"][-1], nominal)} but '
                     f'raises the command jumps from {bp["jumps_per_s"][i0]:.0f} to '
                     f'{bp["jumps_per_s"][-1]:.0f}/s (underestimating by 20 %: '
                     f'{bp["jumps_per_s"][0]:.0f}/s)')
        parts.append(text)
    return ('No paper claims robustness to estimate errors (paper 000 assumes exact estimates, '
            'paper 002 identifies them), so this characterizes how each degrades. '
            + '; '.join(parts) + '.')
