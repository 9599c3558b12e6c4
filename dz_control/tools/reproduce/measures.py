"""The figures of one recorded run of ``dz-run reproduce``, read from its bag.

:func:`metrics_for` gives ``results.json``'s keys of a case's group and the supplementary
figures of the report, from :func:`dz_control.analysis.compute_metrics` and
:mod:`dz_control.metrics`.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dz_control.analysis import compute_metrics
from dz_control.metrics import hf_rms, jumps_per_s, max_abs, rmse, sign_changes_per_s
from dz_control.tools.reproduce.cases import ESTIMATES, Case
from dz_plant.deadzone import DeadZone
from dz_plant.errors import ParameterError

__all__ = ['analysis_window', 'metrics_for']


def analysis_window(run: Any, duration_s: float) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Analysis rows and state rows with stamps in ``[0, T)`` and ``[0, T]``.

    Args:
        run: :class:`~dz_control.analysis.RunData` of a bag.
        duration_s: The run's duration ``T`` (s).

    Returns:
        Boolean masks of the ``controller/analysis`` rows and of the ``joint_states`` rows.
    """
    n_ns = round(duration_s * 1e9)
    return run.analysis_stamp < n_ns, run.state_stamp <= n_ns


def metrics_for(case: Case, run: Any, sections: Mapping[str, Mapping[str, Any]]
                ) -> dict[str, Any]:
    """The figures of one recorded run: ``results.json``'s keys and the supplementary ones.

    Args:
        case: The experiment (selects the figures).
        run: :class:`~dz_control.analysis.RunData` of its bag.
        sections: The parameters it ran with.

    Returns:
        ``{'main': {...}, 'extra': {...}}``: ``main`` holds exactly the issue's keys of the
        group, ``extra`` the supplementary figures.
    """
    m = compute_metrics(run)
    if not m.complete or m.missing_states:
        raise ParameterError(f'{case.name}: incomplete bag ({m.problems}, '
                             f'{m.missing_states} missing states)')
    duration = float(sections['run']['duration_s'])
    rows, states = analysis_window(run, duration)
    dt = m.period_s
    e = run.signal('error')[rows]
    u = run.signal('effort_desired')[rows]
    v = run.signal('voltage')[rows]
    if case.group in ('table1', 'table2'):
        plant = sections['plant']
        dz = DeadZone(**{k: float(plant[f'deadzone.{k}']) for k in ESTIMATES})
        last = int(round(1.0 / dt))
        return {'main': {'rmse_x': m.tracking_rmse, 'rmse_u': m.control_rmse},
                'extra': {'rmse_u_delivered': rmse(dz(v)),
                          'rmse_x_last_1s': rmse(e[-last:]),
                          'max_abs_x': m.max_error, 'final_abs_x': m.final_error,
                          'max_abs_x_last_1s': max_abs(e[-last:]),
                          'x11_final': float(run.position[states][-1, 0])}}
    if case.group.startswith('delay_example'):
        x = run.position[states]
        norm = np.linalg.norm(x, axis=1)
        return {'main': {'max_norm': float(norm.max()), 'final_norm': float(norm[-1])},
                'extra': {'initial_norm': float(norm[0]), 'max_abs_v': max_abs(v),
                          'dac_limit_v': float(min(-sections['plant']['sensors.dac_min_v'],
                                                   sections['plant']['sensors.dac_max_v'])),
                          'chattering': m.chattering, 'tv_command': m.tv_command,
                          'max_norm_last_1s': float(norm[-int(round(1.0 / dt)):].max()),
                          'final_state': x[-1].tolist()}}
    return {'main': {'rmse': m.tracking_rmse, 'max_error': m.max_error,
                     'tv_command': m.tv_command, 'chattering': m.chattering},
            'extra': {'jumps_per_s': jumps_per_s(v, dt), 'hf_rms_command_mV': 1e3 * hf_rms(v, dt),
                      'hf_rms_error_urad': 1e6 * hf_rms(e, dt),
                      'u_sign_changes_per_s': sign_changes_per_s(u, dt),
                      'max_abs_dv': max_abs(np.diff(v)),
                      'final_estimates': m.final_estimates}}
