"""The offline work of ``dz-run reproduce``: robustness sweep and paper 001 ``eta`` (no rclpy).

:func:`offline_work` runs in a worker process started with the ``spawn`` context while the
lockstep runs go, so this module and everything it imports are core modules that import with
rclpy blocked (the batch engine, the Monte Carlo sweep, the scenario loop, the metrics).
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dz_control.batch import simulate_batch
from dz_control.metrics import hf_rms, jumps_per_s, max_abs, rmse
from dz_control.scenario import load_scenario
from dz_control.simulate import simulate
from dz_control.sweep import Distribution, sweep
from dz_control.tools.reproduce.cases import ESTIMATES, Case, case_sections

__all__ = ['DELTAS', 'GRIDS', 'K_DZ_VALUES', 'MC_RUNS', 'MC_SEED', 'ROBUST_CASES',
           'check_offline', 'delay_offline', 'offline_work', 'robustness_case']


#: The relative errors of the inverse's estimates in the robustness grids.
DELTAS = tuple(round(d, 2) for d in np.linspace(-0.2, 0.2, 9))
#: Monte Carlo of the robustness sweep: runs and seed of the draws.
MC_RUNS = 200
MC_SEED = 0
#: k_dz values of the smooth-inverse sensitivity (C4), 1/(N m).
K_DZ_VALUES = (1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)
#: The robustness cases: the lockstep case whose parameters they vary.
ROBUST_CASES = (('C2', Case('pmsm', 'C2', 'pmsm', 'afrc', 'nonsmooth')),
                ('C4', Case('pmsm', 'C4', 'pmsm', 'afrc', 'smooth')),
                ('table1_PDDZ', Case('table1', 'PDDZ', 'cart_pendulum')),
                ('table2_PDDZ', Case('table2', 'PDDZ', 'furuta')))
#: Estimate groups of the grids: each scaled by ``1 + delta`` with the others exact.
GRIDS = {'breakpoints': ('b_p', 'b_n'), 'slopes': ('m_p', 'm_n')}


def _grid_figures(res: Any, rows: slice, dt: float, pendulum: bool) -> dict[str, list[Any]]:
    """Figures of the runs ``rows`` of a batch with traces.

    Args:
        res: :func:`~dz_control.batch.simulate_batch` result with ``voltage`` and ``error``
            traces, one row per run.
        rows: The runs of one grid.
        dt: Sample period (s).
        pendulum: Also the RMSE of the error over the last second (rad).

    Returns:
        One list per figure, one value per run: the batch metrics, ``jumps_per_s`` (1/s),
        ``hf_rms_command_mV`` (mV), ``rmse_x_last_1s`` (rad, pendulums) and ``diverged``.
    """
    out: dict[str, list[Any]] = {k: [float(x) for x in res.metrics[k][rows]] for k in (
        'tracking_rmse', 'max_error', 'control_rmse', 'tv_command', 'chattering')}
    volts = res.traces['voltage'][rows]
    out['jumps_per_s'] = [jumps_per_s(v, dt) for v in volts]
    out['hf_rms_command_mV'] = [1e3 * hf_rms(v, dt) for v in volts]
    if pendulum:
        last = int(round(1.0 / dt))
        out['rmse_x_last_1s'] = [rmse(e[-last:]) for e in res.traces['error'][rows]]
    out['diverged'] = [bool(x) for x in res.diverged[rows]]
    return out


def robustness_case(key: str, case: Case) -> dict[str, Any]:
    """One robustness case: a breakpoint grid, a slope grid and a Monte Carlo.

    Grids: the inverse's ``b_p, b_n`` (breakpoints) or ``m_p, m_n`` (slopes) multiplied by
    ``1 + delta``, ``delta`` in :data:`DELTAS`, the truth unchanged, in one
    :func:`~dz_control.batch.simulate_batch` with traces (for C4 the same batch also runs the
    ``k_dz`` values of :data:`K_DZ_VALUES` with exact estimates). Monte Carlo:
    :func:`~dz_control.sweep.sweep` with each of the four estimates ``* (1 + U(-0.2, 0.2))``
    independently, :data:`MC_RUNS` runs, seed :data:`MC_SEED`. Runs keep the scenario's sensor
    seed in the grids, as the lockstep run does (the noise only enters the torque reading,
    which no controller reads).

    Args:
        key: Name of the case in ``results.json`` (``C2``, ``C4``, ``table1_PDDZ``...).
        case: The lockstep case whose parameters are varied.

    Returns:
        ``delta``, the ``breakpoints`` and ``slopes`` grids (:func:`_grid_figures`), for C4
        ``k_dz``, ``monte_carlo`` (its statistics) and ``wall_s`` (s).
    """
    sections = case_sections(case)
    ctrl = sections['controller']
    duration = sections['run']['duration_s']
    dt = 1.0 / float(sections['plant']['rate_hz'])
    d = np.asarray(DELTAS)
    k_dz = np.asarray(K_DZ_VALUES if key == 'C4' else ())
    n_grid = d.size * len(GRIDS)
    var: dict[str, NDArray[np.float64]] = {}
    for name in ESTIMATES:
        nominal = float(ctrl[f'deadzone.{name}'])
        var[f'controller.deadzone.{name}'] = np.concatenate(
            [nominal * (1.0 + d) if name in members else np.full(d.size, nominal)
             for members in GRIDS.values()] + [np.full(k_dz.size, nominal)])
    if k_dz.size:
        var['controller.k_dz'] = np.concatenate([np.full(n_grid, float(ctrl['k_dz'])), k_dz])
    var['plant.sensors.seed'] = np.full(n_grid + k_dz.size,
                                        float(sections['plant'].get('sensors.seed', 0)))
    t0 = time.perf_counter()
    res = simulate_batch(sections['plant'], ctrl, duration, var, traces=True)
    pendulum = case.group != 'pmsm'
    out: dict[str, Any] = {'delta': list(DELTAS)}
    for i, name in enumerate(GRIDS):
        out[name] = _grid_figures(res, slice(i * d.size, (i + 1) * d.size), dt, pendulum)
    if k_dz.size:
        out['k_dz'] = {'k_dz': list(K_DZ_VALUES),
                       **_grid_figures(res, slice(n_grid, None), dt, pendulum)}
    del res
    mc = sweep(sections, {f'controller.deadzone.{n}': Distribution('rel', -0.2, 0.2)
                          for n in ESTIMATES}, MC_RUNS, MC_SEED, duration_s=duration)
    out['monte_carlo'] = {'n': mc.n, 'seed': mc.seed, 'distribution': 'rel:-0.2:0.2 on each of '
                          + ', '.join(f'controller.deadzone.{n}' for n in ESTIMATES),
                          'diverged': int(np.count_nonzero(mc.diverged)), 'stats': mc.stats}
    out['wall_s'] = time.perf_counter() - t0
    return out


def delay_offline(scenario: str) -> dict[str, Any]:
    """The unmeasured ``eta`` of a paper 001 example from the offline loop of the scenario.

    Args:
        scenario: ``delay_example_1`` or ``delay_example_2``.

    Returns:
        Figures of ``eta`` and of the full state, and the offline ``x`` rows (to check
        against the bag with :func:`check_offline`), plus decimated series for the figure.
    """
    sections = load_scenario(scenario)
    duration = float(sections['run']['duration_s'])
    trace = simulate(sections['plant'], sections['controller'], duration)
    eta = trace.true_state[:, 0]
    full = np.linalg.norm(trace.true_state, axis=1)
    return {'eta_max_abs': max_abs(eta), 'eta_final': float(eta[-1]),
            'full_state_max_norm': float(full.max()), 'full_state_final_norm': float(full[-1]),
            'x': trace.position, 't': trace.t[::20].tolist(), 'eta': eta[::20].tolist(),
            'x_norm': np.linalg.norm(trace.position, axis=1)[::20].tolist()}


def check_offline(offline: dict[str, Any], run_x: NDArray[np.float64]) -> None:
    """Replace the offline ``x`` rows by their largest difference from the bag's ``run_x``.

    Args:
        offline: A :func:`delay_offline` result, changed in place: ``x`` becomes
            ``offline_vs_bag_max_abs_diff``.
        run_x: The recorded joint positions, shape ``(samples, n)``.
    """
    x = offline.pop('x')
    k = min(len(x), len(run_x))
    offline['offline_vs_bag_max_abs_diff'] = max_abs(x[:k] - run_x[:k])


def offline_work() -> dict[str, Any]:
    """Everything offline (no rclpy): the robustness cases and the paper 001 ``eta`` runs.

    Returns:
        ``robustness`` (:func:`robustness_case` per :data:`ROBUST_CASES` key), ``delay``
        (:func:`delay_offline` per example) and ``wall_s`` (s).
    """
    t0 = time.perf_counter()
    out: dict[str, Any] = {'robustness': {key: robustness_case(key, case)
                                          for key, case in ROBUST_CASES}}
    out['delay'] = {key: delay_offline(key) for key in ('delay_example_1', 'delay_example_2')}
    out['wall_s'] = time.perf_counter() - t0
    return out
