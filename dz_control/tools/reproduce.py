"""``dz-run reproduce [--out DIR]``: the three papers' experiments, one command, one report.

Runs every experiment of the papers in lockstep through the real nodes (plant + controller in
one process, :func:`dz_control.ros.compose.run_scenario`), records each run to a rosbag2/MCAP bag, reads
the bags back with :mod:`dz_control.analysis` and writes ``DIR/REPORT.md`` (our tables next to
the published ones, the choices made where a paper is silent, figures, verdicts),
``DIR/results.json`` and the PNG figures (:func:`dz_control.plots.plot_runs`) beside them:

* paper 000, Tables 1 and 2: PD with gravity compensation vs PDDZ on the cart and the Furuta
  pendulum, printed gains, 10 s, RMSE (eq. 27) of ``e12`` and of ``u``;
* paper 001, examples 1 and 2: the backstepping stabilizer with the time-varying dead-zone;
* paper 002: C1-C4 on the PMSM, and C4 with the dead-zone identified on the blocked rotor by
  the identification node (:func:`dz_control.ros.compose.identify_deadzone`);
* robustness: C2, C4 and PDDZ on both pendulums with the inverse's dead-zone estimates off by
  -20 %..+20 %, offline with the batch engine (:mod:`dz_control.batch`, the same core
  functions as the nodes; its nominal point is checked against the lockstep run).

The bags go to ``--bags`` (default ``bags/reproduce-<UTC>/``, not committed); ``DIR`` keeps the
report, ``results.json`` and the figures. Every figure in ``results.json`` is deterministic
(lockstep runs, seeded draws): a second run gives the same numbers, which
``test/integration/test_reproduce.py`` checks against the committed copy.

What is computed where the papers are vague (each stated in the report):

* RMSE of eq. 27 on the sample grid (the controller's ``error`` and ``effort_desired``, u before
  the inverse, from ``controller/analysis`` of the bag); PMSM ``rmse``/``max_error`` likewise,
  ``tv_command`` and ``chattering`` of the sent voltage (``drive/command``), as
  :func:`dz_control.analysis.compute_metrics` defines them.
* Paper 001 norms: ``||(x1..xn)||_2`` of the recorded ``joint_states`` (the unmeasured ``eta``
  is internal to the plant and not published); ``eta`` and the full-state norm come from the
  offline closed loop of the same scenario, whose ``x`` matches the bag's.
"""
from __future__ import annotations

import argparse
import copy
import math
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dz_plant.errors import ParameterError

__all__ = ['CASES', 'PUBLISHED', 'Case', 'case_sections', 'main', 'metrics_for', 'offline_work',
           'reproduce', 'run_case']

#: Published numbers, paper 000 Tables 1 (cart pendulum) and 2 (Furuta), eq. 27 over 10 s.
PUBLISHED: dict[str, dict[str, dict[str, float]]] = {
    'table1': {'PD': {'rmse_x': 4.2487e-4, 'rmse_u': 15.5044},
               'PDDZ': {'rmse_x': 2.1995e-4, 'rmse_u': 7.7534}},
    'table2': {'PD': {'rmse_x': 3.7760e-4, 'rmse_u': 13.6043},
               'PDDZ': {'rmse_x': 2.0158e-4, 'rmse_u': 6.8328}},
}


@dataclass(frozen=True)
class Case:
    """One experiment: a scenario file with the controller and inverse it runs.

    Attributes:
        group: Key of ``results.json`` (``table1``, ``delay_example_1``, ``pmsm``...).
        label: Row of the group (``PD``, ``C2``...); ``''`` for a one-run group.
        scenario: Scenario name in ``config/``.
        controller: Controller to switch to, ``None`` = the file's (gains dropped by
            :func:`~dz_control.scenario.select_controller` when the gain set differs).
        inverse: Inverse to use, ``None`` = the file's.
    """

    group: str
    label: str
    scenario: str
    controller: str | None = None
    inverse: str | None = None

    @property
    def name(self) -> str:
        """Bag and figure name."""
        return f'{self.group}_{self.label}' if self.label else self.group


#: Every lockstep run, in run order. PD is the Lewis et al. baseline of paper 000: PD with
#: gravity compensation, its own printed gains (400, 20; the dataclass defaults), no inverse.
#: C1-C4 are paper 002 section 4.3; the rest of each controller section is the file's.
CASES: tuple[Case, ...] = (
    Case('table1', 'PD', 'cart_pendulum', 'pd_gravity', 'none'),
    Case('table1', 'PDDZ', 'cart_pendulum'),
    Case('table2', 'PD', 'furuta', 'pd_gravity', 'none'),
    Case('table2', 'PDDZ', 'furuta'),
    Case('delay_example_1', '', 'delay_example_1'),
    Case('delay_example_2', '', 'delay_example_2'),
    Case('pmsm', 'C1', 'pmsm', 'afrc', 'none'),
    Case('pmsm', 'C2', 'pmsm', 'afrc', 'nonsmooth'),
    Case('pmsm', 'C3', 'pmsm', 'arc', 'smooth'),
    Case('pmsm', 'C4', 'pmsm', 'afrc', 'smooth'),
)

#: C4 with the identified dead-zone (the identification runs first).
IDENTIFIED = Case('pmsm', 'C4_identified', 'pmsm', 'afrc', 'smooth')

#: Command jumps: |dV| above this (V) per sample. A third of the non-smooth inverse's jump
#: across the band, b_p - b_n = 0.145 V on the PMSM, and ~60x the few-mV steps that encoder
#: quantization causes through k_z = 1000 (which dominate the chattering index).
JUMP_V = 0.05
#: Window of the moving average whose residual is the high-frequency RMS (s): 10 ms passes the
#: reference (<= 0.6 Hz) and the closed-loop transients and keeps sample-to-sample jitter.
HF_WINDOW_S = 0.01
#: The relative errors of the inverse's estimates in the robustness grids.
DELTAS = tuple(round(d, 2) for d in np.linspace(-0.2, 0.2, 9))
#: Monte Carlo of the robustness sweep: runs and seed of the draws.
MC_RUNS = 200
MC_SEED = 0
#: k_dz values of the smooth-inverse sensitivity (C4), 1/(N m).
K_DZ_VALUES = (1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)
_ESTIMATES = ('m_p', 'b_p', 'm_n', 'b_n')


# -- sections and runs --------------------------------------------------------------------------

def case_sections(case: Case) -> dict[str, dict[str, Any]]:
    """The scenario file's sections with the case's controller and inverse."""
    from dz_control.scenario import select_controller
    from dz_control.scenario import load_scenario
    sections = {k: dict(v) for k, v in load_scenario(case.scenario).items()}
    ctrl = sections.setdefault('controller', {})
    if case.controller is not None:
        select_controller(ctrl, case.controller)
    if case.inverse is not None:
        ctrl['inverse'] = case.inverse
    run = sections.setdefault('run', {})
    run['duration_s'] = float(run.get('duration_s', 10.0))
    sections['plant']['duration_s'] = run['duration_s']
    return sections


def run_case(case: Case, bag: Path, *, sections: dict[str, dict[str, Any]] | None = None,
             param_files: Sequence[Path] = ()) -> dict[str, Any]:
    """Run one case in lockstep through the nodes, record it to ``bag``, return its figures.

    Args:
        case: The experiment.
        bag: Bag directory to create (must not exist).
        sections: Parameters to run instead of :func:`case_sections` (C4 identified).
        param_files: Extra parameter files to embed in the bag.

    Returns:
        :func:`metrics_for` of the recorded bag, plus ``wall_s`` (s) and ``run``, the bag's
        :class:`~dz_control.analysis.RunData`.
    """
    from dz_control.analysis import load_run
    from dz_control.ros.compose import run_scenario
    from dz_control.scenario import scenario_path
    sections = case_sections(case) if sections is None else sections
    result = run_scenario(case.name, copy.deepcopy(sections), out_dir=bag, record=True,
                          param_files=[scenario_path(case.scenario), *param_files])
    if result.summary.get('recording_loss'):
        raise ParameterError(f'{case.name}: the recorder lost messages '
                             f'({result.summary["recording_loss"]})')
    run = load_run(bag)
    figures = metrics_for(case, run, sections)
    figures['wall_s'] = result.wall_s
    figures['run'] = run
    if not case.group.startswith('delay'):
        figures['extra']['summary_tracking_rmse'] = result.summary['tracking_rmse']
    return figures


# -- figures of one run -------------------------------------------------------------------------

def jumps_per_s(v: ArrayLike, dt: float, threshold: float = JUMP_V) -> float:
    """Samples with ``|v[k+1] - v[k]| > threshold`` per second (1/s)."""
    v = np.asarray(v, dtype=float)
    return float(np.count_nonzero(np.abs(np.diff(v)) > threshold) / (dt * (v.size - 1))) \
        if v.size > 1 else 0.0


def hf_rms(x: ArrayLike, dt: float, window_s: float = HF_WINDOW_S) -> float:
    """RMS of ``x`` minus its centred moving average over ``window_s`` (edges dropped)."""
    x = np.asarray(x, dtype=float)
    w = max(2, int(round(window_s / dt)))
    if x.size <= 2 * w:
        return math.nan
    smooth = np.convolve(x, np.ones(w) / w, mode='same')
    return float(np.sqrt(np.mean((x - smooth)[w:-w] ** 2)))


def sign_changes_per_s(u: ArrayLike, dt: float) -> float:
    """Sign changes of ``u`` per second (exact zeros skipped), 1/s."""
    s = np.sign(np.asarray(u, dtype=float))
    s = s[s != 0.0]
    return float(np.count_nonzero(s[1:] != s[:-1]) / (dt * (len(u) - 1))) if s.size > 1 else 0.0


def _window(run: Any, duration_s: float) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Analysis rows and state rows with stamps in ``[0, T)`` and ``[0, T]``."""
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
    from dz_control.analysis import compute_metrics
    from dz_plant.deadzone import DeadZone
    m = compute_metrics(run)
    if not m.complete or m.missing_states:
        raise ParameterError(f'{case.name}: incomplete bag ({m.problems}, '
                             f'{m.missing_states} missing states)')
    duration = float(sections['run']['duration_s'])
    rows, states = _window(run, duration)
    dt = m.period_s
    e = run.signal('error')[rows]
    u = run.signal('effort_desired')[rows]
    v = run.signal('voltage')[rows]
    if case.group in ('table1', 'table2'):
        plant = sections['plant']
        dz = DeadZone(**{k: float(plant[f'deadzone.{k}']) for k in _ESTIMATES})
        last = int(round(1.0 / dt))
        return {'main': {'rmse_x': m.tracking_rmse, 'rmse_u': m.control_rmse},
                'extra': {'rmse_u_delivered': float(np.sqrt(np.mean(dz(v) ** 2))),
                          'rmse_x_last_1s': float(np.sqrt(np.mean(e[-last:] ** 2))),
                          'max_abs_x': m.max_error, 'final_abs_x': m.final_error,
                          'max_abs_x_last_1s': float(np.abs(e[-last:]).max()),
                          'x11_final': float(run.position[states][-1, 0])}}
    if case.group.startswith('delay_example'):
        x = run.position[states]
        norm = np.linalg.norm(x, axis=1)
        return {'main': {'max_norm': float(norm.max()), 'final_norm': float(norm[-1])},
                'extra': {'initial_norm': float(norm[0]), 'max_abs_v': float(np.abs(v).max()),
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
                      'max_abs_dv': float(np.abs(np.diff(v)).max()),
                      'final_estimates': m.final_estimates}}


def delay_offline(scenario: str) -> dict[str, Any]:
    """The unmeasured ``eta`` of a paper 001 example from the offline loop of the scenario.

    Returns:
        Figures of ``eta`` and of the full state, and the offline ``x`` rows (to check
        against the bag with :func:`check_offline`), plus decimated series for the figure.
    """
    from dz_control.scenario import load_scenario, simulate
    sections = load_scenario(scenario)
    duration = float(sections['run']['duration_s'])
    trace = simulate(sections['plant'], sections['controller'], duration)
    eta = trace.true_state[:, 0]
    full = np.linalg.norm(trace.true_state, axis=1)
    return {'eta_max_abs': float(np.abs(eta).max()), 'eta_final': float(eta[-1]),
            'full_state_max_norm': float(full.max()), 'full_state_final_norm': float(full[-1]),
            'x': trace.position, 't': trace.t[::20].tolist(), 'eta': eta[::20].tolist(),
            'x_norm': np.linalg.norm(trace.position, axis=1)[::20].tolist()}


def check_offline(offline: dict[str, Any], run_x: NDArray[np.float64]) -> None:
    """Replace the offline ``x`` rows by their largest difference from the bag's ``run_x``."""
    x = offline.pop('x')
    k = min(len(x), len(run_x))
    offline['offline_vs_bag_max_abs_diff'] = float(np.abs(x[:k] - run_x[:k]).max())


# -- robustness (offline, batch engine) ---------------------------------------------------------

#: The robustness cases: the lockstep case whose parameters they vary.
ROBUST_CASES = (('C2', Case('pmsm', 'C2', 'pmsm', 'afrc', 'nonsmooth')),
                ('C4', Case('pmsm', 'C4', 'pmsm', 'afrc', 'smooth')),
                ('table1_PDDZ', Case('table1', 'PDDZ', 'cart_pendulum')),
                ('table2_PDDZ', Case('table2', 'PDDZ', 'furuta')))
#: Estimate groups of the grids: each scaled by ``1 + delta`` with the others exact.
GRIDS = {'breakpoints': ('b_p', 'b_n'), 'slopes': ('m_p', 'm_n')}


def _grid_figures(res: Any, rows: slice, dt: float, pendulum: bool) -> dict[str, list[Any]]:
    """Figures of the runs ``rows`` of a batch with traces."""
    out: dict[str, list[Any]] = {k: [float(x) for x in res.metrics[k][rows]] for k in (
        'tracking_rmse', 'max_error', 'control_rmse', 'tv_command', 'chattering')}
    volts = res.traces['voltage'][rows]
    out['jumps_per_s'] = [jumps_per_s(v, dt) for v in volts]
    out['hf_rms_command_mV'] = [1e3 * hf_rms(v, dt) for v in volts]
    if pendulum:
        last = int(round(1.0 / dt))
        out['rmse_x_last_1s'] = [float(np.sqrt(np.mean(e[-last:] ** 2)))
                                 for e in res.traces['error'][rows]]
    out['diverged'] = [bool(x) for x in res.diverged[rows]]
    return out


def robustness_case(key: str, case: Case) -> dict[str, Any]:
    """One robustness case: a breakpoint grid, a slope grid and a Monte Carlo.

    Grids: the inverse's ``b_p, b_n`` (breakpoints) or ``m_p, m_n`` (slopes) multiplied by
    ``1 + delta``, ``delta`` in :data:`DELTAS`, the truth unchanged, in one
    :func:`~dz_control.batch.simulate_batch` with traces (for C4 the same batch also runs the
    ``k_dz`` values of :data:`K_DZ_VALUES` with exact estimates). Monte Carlo:
    :func:`~dz_control.batch.sweep` with each of the four estimates ``* (1 + U(-0.2, 0.2))``
    independently, :data:`MC_RUNS` runs, seed :data:`MC_SEED`. Runs keep the scenario's sensor
    seed in the grids, as the lockstep run does (the noise only enters the torque reading,
    which no controller reads).
    """
    from dz_control.batch import simulate_batch
    from dz_control.sweep import Distribution, sweep
    sections = case_sections(case)
    ctrl = sections['controller']
    duration = sections['run']['duration_s']
    dt = 1.0 / float(sections['plant']['rate_hz'])
    d = np.asarray(DELTAS)
    k_dz = np.asarray(K_DZ_VALUES if key == 'C4' else ())
    n_grid = d.size * len(GRIDS)
    var: dict[str, NDArray[np.float64]] = {}
    for name in _ESTIMATES:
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
                          for n in _ESTIMATES}, MC_RUNS, MC_SEED, duration_s=duration)
    out['monte_carlo'] = {'n': mc.n, 'seed': mc.seed, 'distribution': 'rel:-0.2:0.2 on each of '
                          + ', '.join(f'controller.deadzone.{n}' for n in _ESTIMATES),
                          'diverged': int(np.count_nonzero(mc.diverged)), 'stats': mc.stats}
    out['wall_s'] = time.perf_counter() - t0
    return out


def offline_work() -> dict[str, Any]:
    """Everything offline (no rclpy): the robustness cases and the paper 001 ``eta`` runs."""
    t0 = time.perf_counter()
    out: dict[str, Any] = {'robustness': {key: robustness_case(key, case)
                                          for key, case in ROBUST_CASES}}
    out['delay'] = {key: delay_offline(key) for key in ('delay_example_1', 'delay_example_2')}
    out['wall_s'] = time.perf_counter() - t0
    return out


# -- the report ---------------------------------------------------------------------------------

def yaml_notes(scenario: str, keys: Sequence[str]) -> list[str]:
    """The scenario file's own comments on ``keys`` (``section.param``), as Markdown bullets.

    Each bullet is the file's line ``param: value  # comment`` with the full-line comments
    directly above it, so the report quotes the reason next to the value, from one source.
    """
    from dz_control.scenario import scenario_path
    lines = scenario_path(scenario).read_text().splitlines()
    out: list[str] = []
    for key in keys:
        section, _, param = key.partition('.')
        in_section = False
        for i, line in enumerate(lines):
            if not line.startswith(' ') and line.rstrip().endswith(':'):
                in_section = line.rstrip()[:-1] == section
                continue
            stripped = line.strip()
            if not in_section or not stripped.startswith(f'{param}:'):
                continue
            above: list[str] = []
            j = i - 1
            # Full-line comments directly above, except continuations of an inline comment
            # (indented past the key column), which belong to the key before.
            while j >= 0 and lines[j].strip().startswith('#') and \
                    _indent(lines[j]) <= _indent(line):
                above.insert(0, lines[j].strip().lstrip('#').strip())
                j -= 1
            code, _, inline = stripped.partition('#')
            k = i + 1
            while k < len(lines) and lines[k].strip().startswith('#') and \
                    _indent(lines[k]) > _indent(line):
                inline += ' ' + lines[k].strip().lstrip('#').strip()
                k += 1
            block, inline = ' '.join(above), inline.strip()
            text = f'- `{section}.{code.strip()}`'
            if block and inline:
                text += f' ({inline}): {block}'
            elif block or inline:
                text += f': {block or inline}'
            out.append(text)
            break
    return out


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def yaml_header(scenario: str) -> str:
    """The scenario file's leading comment block, joined."""
    from dz_control.scenario import scenario_path
    text = []
    for line in scenario_path(scenario).read_text().splitlines():
        if not line.startswith('#'):
            break
        text.append(line.lstrip('#').strip())
    return ' '.join(x for x in text if x)


_NOTES = {
    'cart_pendulum': ('controller.controller', 'plant.rate_hz', 'plant.substeps',
                      'plant.deadzone.m_p',
                      'plant.deadzone.b_p', 'plant.deadzone.m_n', 'plant.deadzone.b_n',
                      'plant.initial_state', 'plant.physics.cart_damping',
                      'plant.sensors.torque_noise_std', 'controller.inverse', 'controller.model',
                      'controller.deadzone.m_p', 'controller.reference.kind',
                      'controller.reference.offset', 'controller.gains.k_sign'),
    'furuta': ('controller.controller', 'plant.rate_hz', 'plant.deadzone.m_p',
               'plant.initial_state',
               'plant.physics.arm_mass', 'plant.physics.arm_damping',
               'controller.deadzone.m_p', 'controller.reference.kind',
               'controller.gains.k_sign'),
    'delay_example_1': ('plant.rate_hz', 'plant.substeps', 'plant.deadzone.b_p_amp',
                        'plant.deadzone.b_n_amp', 'plant.initial_state', 'plant.physics.delay_s',
                        'plant.sensors.dac_min_v', 'plant.sensors.encoder_counts_per_rev',
                        'controller.inverse', 'controller.deadzone.b_p', 'controller.gains.g'),
    'delay_example_2': ('plant.rate_hz', 'plant.substeps', 'plant.deadzone.b_p',
                        'plant.physics.odd_even_powers', 'plant.sensors.dac_min_v',
                        'controller.inverse', 'controller.deadzone.b_p', 'controller.gains.g'),
    'pmsm': ('plant.rate_hz', 'plant.physics.friction_enabled', 'plant.physics.coulomb_friction',
             'plant.physics.static_friction', 'plant.physics.cogging_amplitude',
             'plant.physics.disturbance_amplitude', 'plant.sensors.dac_min_v',
             'plant.sensors.torque_noise_std', 'controller.controller', 'controller.k_dz',
             'controller.deadzone.m_p', 'controller.gains.theta_min',
             'controller.gains.lambda_0', 'controller.gains.eps', 'controller.gains.b_d',
             'controller.gains.effort_limit', 'controller.gains.robust_gain_limit',
             'identify.sweep.v_min', 'identify.sweep.step_v', 'identify.sweep.settle_s',
             'identify.sweep.hold_s', 'identify.outlier_threshold'),
}


def _g(x: Any, spec: str = '.4e') -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return '-'
    return format(x, spec)


def _pct(a: float, b: float) -> str:
    """``a`` relative to ``b`` as a signed percentage."""
    return f'{100.0 * (a / b - 1.0):+.1f} %'


def claim_ratio(ratio: float) -> str:
    """Verdict on "PDDZ beats PD by about 2x" from the ratio PDDZ/PD of one RMSE.

    HOLDS for a ratio in [0.4, 0.6] (2x within 20 %), HOLDS PARTLY for another ratio below 1
    (better, not by 2x), DOES NOT HOLD for a ratio >= 0.95 (within 5 % or worse).
    """
    if 0.4 <= ratio <= 0.6:
        return 'HOLDS'
    if ratio < 0.95:
        return 'HOLDS PARTLY'
    return 'DOES NOT HOLD'


def _gains_text(sections: Mapping[str, Mapping[str, Any]]) -> str:
    from dz_control.config import controller_defaults
    ctrl = sections['controller']
    specs = controller_defaults(ctrl['controller'])
    gains = {k[6:]: ctrl.get(k, spec.default) for k, spec in specs.items()
             if k.startswith('gains.')}
    return ', '.join(f'{k} = {v:g}' if isinstance(v, float) else f'{k} = {v}'
                     for k, v in gains.items())


def _pendulum_section(key: str, title: str, scenario: str, res: dict[str, Any],
                      extra: dict[str, Any], figs: Sequence[str]) -> tuple[list[str], dict]:
    pub = PUBLISHED[key]
    ours = res[key]
    pd_sec = case_sections(Case(key, 'PD', scenario, 'pd_gravity', 'none'))
    dz_sec = case_sections(Case(key, 'PDDZ', scenario))
    r_x = ours['PDDZ']['rmse_x'] / ours['PD']['rmse_x']
    r_u = ours['PDDZ']['rmse_u'] / ours['PD']['rmse_u']
    p_x = pub['PDDZ']['rmse_x'] / pub['PD']['rmse_x']
    p_u = pub['PDDZ']['rmse_u'] / pub['PD']['rmse_u']
    ex_pd, ex_dz = extra[f'{key}_PD'], extra[f'{key}_PDDZ']
    verdict = {'rmse_x': claim_ratio(r_x), 'rmse_u': claim_ratio(r_u)}
    lines = [
        f'## {title}', '',
        f'**Setup.** `config/{scenario}.yaml`, 10 s in lockstep through the plant and controller '
        'nodes, recorded to a bag. PD with gravity compensation (`pd_gravity`, no inverse): '
        f'{_gains_text(pd_sec)}. PDDZ (`pddz` + non-smooth inverse, eqs. 17-18): '
        f'{_gains_text(dz_sec)}. RMSE (eq. 27) on the 2 kHz sample grid of `e12` (rad, '
        '`error` of `controller/analysis`) and of `u` (the law\'s output before the inverse, '
        '`effort_desired`, N or N m).', '',
        f'**Choices where the paper is silent** (quoted from `config/{scenario}.yaml`): '
        f'{yaml_header(scenario)}', '',
        *yaml_notes(scenario, _NOTES[scenario]), '',
        '| | RMSE x, PD | RMSE u, PD | RMSE x, PDDZ | RMSE u, PDDZ | PDDZ/PD x | PDDZ/PD u |',
        '|---|---|---|---|---|---|---|',
        f'| paper 000 | {pub["PD"]["rmse_x"]:.4e} | {pub["PD"]["rmse_u"]:.4f} | '
        f'{pub["PDDZ"]["rmse_x"]:.4e} | {pub["PDDZ"]["rmse_u"]:.4f} | {p_x:.3f} | {p_u:.3f} |',
        f'| ours | {ours["PD"]["rmse_x"]:.4e} | {ours["PD"]["rmse_u"]:.4f} | '
        f'{ours["PDDZ"]["rmse_x"]:.4e} | {ours["PDDZ"]["rmse_u"]:.4f} | {r_x:.3f} | {r_u:.3f} |',
        '',
        'Supplementary (same runs): RMSE of the effort the actuator delivered, `DZ(v)` with the '
        'true dead-zone; RMSE of `e12` over the last second (the regime near the upright '
        'equilibrium where the dead-zone matters); `|e12|` at 10 s; `x11(10 s)` (not fed back).',
        '',
        '| | RMSE DZ(v) | RMSE e12, last 1 s | final abs e12 | max abs e12 | x11(10 s) |',
        '|---|---|---|---|---|---|',
        *[f'| {lab} | {ex["rmse_u_delivered"]:.4f} | {ex["rmse_x_last_1s"]:.3e} | '
          f'{ex["final_abs_x"]:.3e} | {ex["max_abs_x"]:.4f} | {ex["x11_final"]:.2f} |'
          for lab, ex in (('PD', ex_pd), ('PDDZ', ex_dz))], '',
        *[f'![{f}]({f})' for f in figs], '',
        '| claim (paper 000) | paper | ours | verdict |', '|---|---|---|---|',
        f'| PDDZ beats PD on RMSE x by about 2x | {p_x:.3f} | {r_x:.3f} | '
        f'{verdict["rmse_x"]} |',
        f'| PDDZ beats PD on RMSE u by about 2x | {p_u:.3f} | {r_u:.3f} | '
        f'{verdict["rmse_u"]} |', '']
    last = ex_dz['rmse_x_last_1s'] / ex_pd['rmse_x_last_1s']
    # The decay time constant an exponential e0 exp(-t/tau) needs for the published RMSE.
    tau_pub = 2.0 * 10.0 * pub['PD']['rmse_x'] ** 2 / ex_pd['max_abs_x'] ** 2
    lines += [
        f'**Verdict.** On the control effort the claim {verdict["rmse_u"].lower()}: PDDZ\'s RMSE '
        f'u is {r_u:.2f} of PD\'s (paper: {p_u:.2f}), consistent with the halved K_p acting on '
        f'the same transient. On the angle it {verdict["rmse_x"].lower()}: RMSE e12 is '
        f'{r_x:.2f} of PD\'s (paper: {p_x:.2f}). Our RMSE x is '
        f'{ours["PD"]["rmse_x"] / pub["PD"]["rmse_x"]:.0f}x the published value for both laws: '
        'eq. 27 over 10 s is dominated by the initial 0.1 rad tilt, which both laws remove at a '
        'similar rate (same K_d). The paper\'s figures start near 0.1 rad too, but a published '
        f'RMSE of {pub["PD"]["rmse_x"]:.1e} rad over 10 s would need that error to decay with a '
        f'time constant of {1e3 * tau_pub:.2g} ms (2 T RMSE^2 / e0^2), which no PD with these '
        'gains does; we could not find the initial state, horizon or normalization that gives '
        'the published values, so we report ours as computed. Where the dead-zone acts, near '
        f'the equilibrium, PDDZ is far better: over the last second its RMSE e12 is {last:.3f} '
        f'of PD\'s ({ex_dz["rmse_x_last_1s"]:.1e} vs {ex_pd["rmse_x_last_1s"]:.1e} rad), PD, '
        f'without an inverse, still oscillating by up to {1e3 * ex_pd["max_abs_x_last_1s"]:.2g} '
        f'mrad there (PDDZ {1e3 * ex_dz["max_abs_x_last_1s"]:.2g} mrad). So the compensation '
        'works as the paper says, but its 2x on the RMSE of eq. 27 over 10 s is not reproduced.',
        '']
    return lines, verdict


def _delay_section(key: str, title: str, res: dict[str, Any], extra: dict[str, Any],
                   figs: Sequence[str]) -> tuple[list[str], str]:
    ours = res[key]
    ex = extra[key]
    off = extra[f'{key}_offline']
    bounded = math.isfinite(ours['max_norm']) and ex['max_abs_v'] < ex['dac_limit_v']
    converges = ex['max_norm_last_1s'] < 0.05 * ex['initial_norm']
    verdict = 'HOLDS' if bounded and converges else (
        'HOLDS PARTLY' if bounded else 'DOES NOT HOLD')
    n = len(ex['final_state'])
    lines = [
        f'## {title}', '',
        f'**Setup.** `config/{key}.yaml`: the backstepping stabilizer with bound-based '
        'overcompensation (the non-smooth inverse with the Assumption 2 bounds), gains '
        f'{_gains_text(case_sections(Case(key, "", key)))}, 10 s in lockstep through the nodes, '
        'recorded. The plant publishes x1..x' f'{n} as joint states; eta is unmeasured and '
        'internal to the plant, so **the norm reported is ||(x1..x' f'{n})||_2 of the recorded '
        'joint states** (`max_norm` over [0, 10] s, `final_norm` at t = 10 s). Eta and the '
        'full-state norm come from the offline loop of the same scenario (same core), whose x '
        f'matches the bag to {off["offline_vs_bag_max_abs_diff"]:.1e}.', '',
        f'**Choices where the paper is silent** (quoted from `config/{key}.yaml`): '
        f'{yaml_header(key)}', '',
        *yaml_notes(key, _NOTES[key]), '',
        '| | max norm | final norm | initial norm | max norm, last 1 s | max abs v | '
        'max abs eta | eta(10 s) | full-state final norm |',
        '|---|---|---|---|---|---|---|---|---|',
        '| paper 001 | bounded (figures only) | "neighbourhood of zero" | | | | bounded | | |',
        f'| ours | {ours["max_norm"]:.4f} | {ours["final_norm"]:.3e} | {ex["initial_norm"]:.4f} '
        f'| {ex["max_norm_last_1s"]:.3e} | {ex["max_abs_v"]:.2f} | {off["eta_max_abs"]:.4f} | '
        f'{off["eta_final"]:.3e} | {off["full_state_final_norm"]:.3e} |', '',
        *[f'![{f}]({f})' for f in figs], '',
        '| claim (paper 001) | ours | verdict |', '|---|---|---|',
        f'| all signals bounded, states to a neighbourhood of zero | max norm '
        f'{ours["max_norm"]:.3g}, final norm {ours["final_norm"]:.2e} '
        f'({100 * ours["final_norm"] / ex["initial_norm"]:.2f} % of the initial) | {verdict} |',
        '',
        f'**Verdict.** The claim {verdict.lower()} in our emulation. Rule: bounded = every '
        'recorded state finite and the command inside the DAC range (never saturated); '
        'converging = the norm stays below 5 % of the initial norm over the whole last second. '
        'The paper publishes trajectories only, so there is no number to compare. The norm '
        f'peaks at {ours["max_norm"]:.3g} (initial {ex["initial_norm"]:.3g}; the largest '
        f'command is |v| = {ex["max_abs_v"]:.1f} of the +-{ex["dac_limit_v"]:g} range) and '
        f'ends at {ours["final_norm"]:.1e}, {100 * ours["final_norm"] / ex["initial_norm"]:.2g} '
        '% of the initial norm: a neighbourhood of zero, not zero. The overcompensation keeps '
        f'switching there (chattering index of v {ex["chattering"]:.0f}/s, command total '
        f'variation {ex["tv_command"]:.0f}), the price of compensating by the bounds.',
        '']
    return lines, verdict


def _pmsm_section(res: dict[str, Any], extra: dict[str, Any], ident: dict[str, Any],
                  figs: Sequence[str]) -> tuple[list[str], dict[str, str]]:
    p = res['pmsm']
    order = ('C1', 'C2', 'C3', 'C4', 'C4_identified')
    law = {'C1': 'AFRC, no compensation', 'C2': 'AFRC + non-smooth inverse',
           'C3': 'ARC + smooth inverse', 'C4': 'AFRC + smooth inverse',
           'C4_identified': 'C4, identified dead-zone'}
    best = min(('C1', 'C2', 'C3', 'C4'), key=lambda c: p[c]['rmse'])
    margin = min(p[c]['rmse'] for c in ('C1', 'C2', 'C3')) / p['C4']['rmse'] - 1.0
    c3_gain = 1.0 - p['C4']['rmse'] / p['C3']['rmse']
    ex2, ex4 = extra['pmsm_C2'], extra['pmsm_C4']
    chat = p['C2']['chattering'] / p['C4']['chattering']
    jump = ex2['jumps_per_s'] / ex4['jumps_per_s']
    hf = ex2['hf_rms_command_mV'] / ex4['hf_rms_command_mV']
    track_all = max(p[c]['max_error'] for c in order) < 1e-3
    noisy = ex2['hf_rms_error_urad'] / ex4['hf_rms_error_urad']
    verdicts = {
        'all_track': 'HOLDS' if track_all else 'DOES NOT HOLD',
        'c4_best': ('HOLDS' if margin >= 0.1 else 'HOLDS PARTLY') if best == 'C4'
        else 'DOES NOT HOLD',
        'c4_vs_c3': 'HOLDS' if c3_gain >= 0.2 else ('HOLDS PARTLY' if c3_gain > 0.0
                                                   else 'DOES NOT HOLD'),
        'c2_chatters': 'HOLDS' if min(chat, jump, hf) >= 1.5 else (
            'HOLDS PARTLY' if max(chat, jump, hf) >= 1.5 else 'DOES NOT HOLD'),
        'c2_noisy': 'HOLDS' if noisy >= 1.5 else ('HOLDS PARTLY' if noisy > 1.1
                                                  else 'DOES NOT HOLD'),
    }
    kdz = res['robustness']['C4']['k_dz']
    cfg = case_sections(Case('pmsm', 'C4', 'pmsm'))['controller']
    k_nom = float(cfg['k_dz'])
    fit = ident['fit']
    lines = [
        '## Paper 002: AFRC of a PMSM with smooth-inverse dead-zone compensation (C1-C4)', '',
        '**Setup.** `config/pmsm.yaml`: the paper\'s plant (J, B, identified dead-zone) with our '
        'friction, cogging and disturbance, the rig\'s sensors (16-bit DAC, 2^23-count encoder, '
        'velocity by differencing), x_d of section 4.3, 10 s at 2 kHz in lockstep through the '
        'nodes, recorded. C1 = AFRC + no compensation, C2 = AFRC + non-smooth inverse, C3 = ARC '
        '+ smooth inverse, C4 = AFRC + smooth inverse, all with the same file\'s gains: '
        f'{_gains_text({"controller": cfg})}; k_dz = {k_nom:g}. C4_identified: the '
        'identification node first runs the blocked-rotor staircase on the plant node '
        '(lockstep), fits the dead-zone, and C4 runs with the fitted estimates instead of the '
        'paper\'s values. `rmse` = eq. 27 of '
        'the tracking error (rad), `max_error` (rad), `tv_command` = sum |dV| of the sent '
        'voltage (V), `chattering` = sign changes of dV per second (1/s), as '
        '`dz_control.metrics` defines them.', '',
        '**Choices where the paper is silent** (quoted from `config/pmsm.yaml`):', '',
        *yaml_notes('pmsm', _NOTES['pmsm']), '',
        '| case | law | rmse (rad) | max_error (rad) | tv_command (V) | chattering (1/s) |',
        '|---|---|---|---|---|---|',
        *[f'| {c} | {law[c]} | {p[c]["rmse"]:.4e} | {p[c]["max_error"]:.4e} | '
          f'{p[c]["tv_command"]:.2f} | {p[c]["chattering"]:.1f} |' for c in order],
        '| paper 002 | | no number published: "all track well, C4 best, C4 much better than '
        'C3" (Fig. 6) | | "C2 chatters near u = 0, C4 smooth" (Figs. 7-8) | |', '',
        'Supplementary command and error figures (same runs, defined in '
        '`dz_control/tools/reproduce.py`): `jumps/s` = samples with |dV| > '
        f'{1e3 * JUMP_V:g} mV per second (a third of the non-smooth inverse\'s jump across the '
        'band, 145 mV); HF RMS = RMS of the signal minus its '
        f'{1e3 * HF_WINDOW_S:g} ms moving average; u sign changes/s = how often the demand '
        'crosses zero (each crossing is a band jump for an inverse).', '',
        '| case | jumps/s | HF RMS of V (mV) | HF RMS of e (urad) | u sign changes/s | '
        'max abs dV (V) |', '|---|---|---|---|---|---|',
        *[f'| {c} | {extra["pmsm_" + c]["jumps_per_s"]:.1f} | '
          f'{extra["pmsm_" + c]["hf_rms_command_mV"]:.2f} | '
          f'{extra["pmsm_" + c]["hf_rms_error_urad"]:.3f} | '
          f'{extra["pmsm_" + c]["u_sign_changes_per_s"]:.1f} | '
          f'{extra["pmsm_" + c]["max_abs_dv"]:.3f} |' for c in order], '',
        'Identified dead-zone (blocked rotor, identification node, '
        f'{ident["wall_s"]:.1f} s wall) against the truth (the paper\'s values):', '',
        '| | m_p (N m/V) | b_p (V) | m_n (N m/V) | b_n (V) |', '|---|---|---|---|---|',
        '| truth | ' + ' | '.join(f'{ident["truth"][k]:.5g}' for k in _ESTIMATES) + ' |',
        '| fit | ' + ' | '.join(f'{fit[k]:.5g}' for k in _ESTIMATES) + ' |',
        '| 95 % CI | ' + ' | '.join(f'[{ident["ci"][k][0]:.5g}, {ident["ci"][k][1]:.5g}]'
                                     for k in _ESTIMATES) + ' |', '',
        'Smooth-inverse shape gain (C4 offline, batch engine, exact estimates):', '',
        '| k_dz (1/(N m)) | ' + ' | '.join(f'{k:g}' for k in kdz['k_dz']) + ' |',
        '|---|' + '---|' * len(kdz['k_dz']),
        '| rmse (rad) | ' + ' | '.join(f'{x:.3e}' for x in kdz['tracking_rmse']) + ' |',
        '| chattering (1/s) | ' + ' | '.join(f'{x:.0f}' for x in kdz['chattering']) + ' |',
        '| jumps/s | ' + ' | '.join(f'{x:.1f}' for x in kdz['jumps_per_s']) + ' |',
        '| HF RMS of V (mV) | ' + ' | '.join(f'{x:.2f}' for x in kdz['hf_rms_command_mV'])
        + ' |', '',
        *[f'![{f}]({f})' for f in figs], '',
        'Verdict rules: "all track well" holds for a max error below 1 mrad; "C4 tracks best" '
        'HOLDS when C4 has the lowest rmse by >= 10 %, HOLDS PARTLY when lowest by less (a '
        'margin the unpublished friction and noise could flip); "much better than C3" HOLDS '
        'for >= 20 % lower rmse, PARTLY for lower; "C2 chatters, C4 smooth" HOLDS when C2/C4 '
        '>= 1.5 on all three of the chattering index, jumps/s and HF RMS of V, PARTLY on some; '
        '"C2\'s tracking error is noisy" HOLDS when C2/C4 >= 1.5 on the HF RMS of e, PARTLY '
        'above 1.1.',
        '',
        '| claim (paper 002) | ours | verdict |', '|---|---|---|',
        f'| all four track well | max error <= {max(p[c]["max_error"] for c in order):.2e} rad '
        f'(x_d spans 0.27 +- 0.27 rad) | {verdicts["all_track"]} |',
        f'| C4 tracks best | lowest rmse: {best}; the best of C1-C3 is {100 * margin:+.1f} % '
        f'above C4 | {verdicts["c4_best"]} |',
        f'| C4 much better than C3 (fuzzy term) | C4 rmse {100 * c3_gain:.1f} % below C3 | '
        f'{verdicts["c4_vs_c3"]} |',
        f'| C2\'s voltage chatters near u = 0, C4\'s is smooth | C2/C4: chattering index '
        f'{chat:.3f}, jumps/s {jump:.3f}, HF RMS {hf:.3f} | {verdicts["c2_chatters"]} |',
        f'| C2\'s tracking error is very noisy (Remark 1) | C2/C4 HF RMS of e {noisy:.3f} | '
        f'{verdicts["c2_noisy"]} |', '',
        f'**Verdict.** All four track well (max error {max(p[c]["max_error"] for c in order):.1e}'
        ' rad). '
        + (f'C4 has the lowest RMSE, but only by {100 * margin:.1f} % over the next best, and '
           f'{100 * c3_gain:.1f} % over C3, not the "much better" of the paper. '
           if best == 'C4' else f'C4 is not the best: {best} is. ')
        + f'The "C2 chatters, C4 is smooth" claim does not separate in our emulation: the '
        f'chattering index as defined is {p["C2"]["chattering"]:.0f}/s for C2 and '
        f'{p["C4"]["chattering"]:.0f}/s for C4 (every case is near '
        f'{min(p[c]["chattering"] for c in order):.0f}-'
        f'{max(p[c]["chattering"] for c in order):.0f}/s: it counts the direction changes '
        'that encoder quantization, differenced into the velocity and amplified by k_z = 1000, '
        'causes on every command). The additional metrics do not separate them either: C2 '
        f'makes {ex2["jumps_per_s"]:.1f} jumps > {1e3 * JUMP_V:g} mV per second and C4 '
        f'{ex4["jumps_per_s"]:.1f}, with HF RMS {ex2["hf_rms_command_mV"]:.1f} vs '
        f'{ex4["hf_rms_command_mV"]:.1f} mV. The reason is measured, not assumed: the demand u '
        f'crosses zero {ex4["u_sign_changes_per_s"]:.0f} times per second in C4 (noise-driven), '
        f'and at k_dz = {k_nom:g} the smooth inverse\'s transition (about 1/k_dz = '
        f'{1.0 / k_nom:.2g} N m wide) is narrower than that noise, so it jumps across the band '
        'like the non-smooth one. The k_dz table shows whether another k_dz would help: '
        + _kdz_sentence(kdz, k_nom, ex2['jumps_per_s'])
        + (' C2\'s tracking error is not noisier than C4\'s either (HF RMS of e '
           f'{ex2["hf_rms_error_urad"]:.2f} vs {ex4["hf_rms_error_urad"]:.2f} urad), against '
           'Remark 1.' if verdicts['c2_noisy'] != 'HOLDS' else '')
        + ' Our C4 with the identified dead-zone tracks within '
        + f'{_pct(p["C4_identified"]["rmse"], p["C4"]["rmse"])} of C4 with the paper\'s values '
        '(the fit is within 0.1 % of the truth). Unlike every other figure of this report, '
        'C4_identified is reproducible to about 1e-4 relative, not bit for bit: the '
        'identification node starts its staircase when the plant\'s lock-rotor service answers, '
        'a wall-clock event, so the sweep\'s alignment to the samples, and the fit in its sixth '
        'digit, vary from run to run.',
        '']
    return lines, verdicts


def _kdz_sentence(kdz: Mapping[str, Any], k_nom: float, c2_jumps: float) -> str:
    ks = list(kdz['k_dz'])
    jumps, rm = np.asarray(kdz['jumps_per_s']), np.asarray(kdz['tracking_rmse'])
    i_nom = ks.index(k_nom) if k_nom in ks else int(np.argmin(np.abs(np.asarray(ks) - k_nom)))
    i_min, i_best = int(np.argmin(jumps)), int(np.argmin(rm))
    smoother = jumps[i_min] <= c2_jumps / 1.5
    text = (f'over k_dz = {ks[0]:g}..{ks[-1]:g} the fewest jumps are {jumps[i_min]:.1f}/s (at '
            f'k_dz = {ks[i_min]:g}; C2: {c2_jumps:.1f}/s), so '
            + ('a smaller k_dz does make C4 smoother than C2' if smoother else
               'no k_dz makes C4 1.5x smoother than C2'))
    low = [i for i, k in enumerate(ks) if k < k_nom]
    if low:
        text += (f'; below k_dz = {k_nom:g} the band is under-compensated and the jumps rise '
                 f'(k_dz = {ks[low[0]]:g}: {jumps[low[0]]:.0f}/s, the uncompensated C1 level), '
                 'the loop fighting the band instead')
    return text + (f'. The RMSE is lowest at k_dz = {ks[i_best]:g} '
                   f'({_pct(rm[i_best], rm[i_nom])} vs k_dz = {ks[i_nom]:g}).')


def _robust_section(rob: dict[str, Any], res: dict[str, Any], extra: Mapping[str, Any],
                    figs: Sequence[str]) -> list[str]:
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
                f'{_pct(worst, nominal)} RMSE, Monte Carlo p95 '
                f'{_pct(mc["stats"]["tracking_rmse"]["p95"], nominal)}, max '
                f'{_pct(mc["stats"]["tracking_rmse"]["max"], nominal)}, '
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
                     f'20 % changes the RMSE by {_pct(bp["tracking_rmse"][-1], nominal)} but '
                     f'raises the command jumps from {bp["jumps_per_s"][i0]:.0f} to '
                     f'{bp["jumps_per_s"][-1]:.0f}/s (underestimating by 20 %: '
                     f'{bp["jumps_per_s"][0]:.0f}/s)')
        parts.append(text)
    return ('No paper claims robustness to estimate errors (paper 000 assumes exact estimates, '
            'paper 002 identifies them), so this characterizes how each degrades. '
            + '; '.join(parts) + '.')


def _plot_curves(rob: Mapping[str, Any], delay: Mapping[str, Any], out: Path) -> list[str]:
    """Two figures dz-analyze has no function for: RMSE vs estimate error, delay norms."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    keys = [key for key, _ in ROBUST_CASES]
    fig, axes = plt.subplots(1, len(keys), figsize=(12.0, 3.4))
    d = 100.0 * np.asarray(DELTAS)
    for ax, key in zip(axes, keys):
        figure = 'rmse_x_last_1s' if key.startswith('table') else 'tracking_rmse'
        for grid, style in zip(GRIDS, ('o-', 's--')):
            ax.plot(d, rob[key][grid][figure], style, ms=3, lw=1.0, label=grid)
        ax.set_title(key + (' (e12, last 1 s)' if key.startswith('table') else ''), fontsize=9)
        ax.set_xlabel('estimate error (%)')
        ax.grid(alpha=0.3)
    axes[0].set_ylabel('RMSE (rad)')
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / 'robustness.png', dpi=100)
    plt.close(fig)
    fig, axes = plt.subplots(1, len(delay), figsize=(10.0, 3.4))
    for ax, (key, off) in zip(np.atleast_1d(axes), delay.items()):
        ax.semilogy(off['t'], off['x_norm'], lw=1.0, label='||(x1..xn)||')
        ax.semilogy(off['t'], np.abs(off['eta']), lw=1.0, label='|eta|')
        ax.set_title(f'{key} (offline loop, same core)', fontsize=9)
        ax.set_xlabel('time (s)')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / 'delay_norms.png', dpi=100)
    plt.close(fig)
    return ['robustness.png', 'delay_norms.png']


def _figures(runs: Sequence[Any], group: str, out: Path, drop: Sequence[str] = ()) -> list[str]:
    """dz-analyze's figures (:func:`~dz_control.plots.plot_runs`) of ``runs`` into ``out``:
    ``<bag>_tracking.png``, ``<bag>_estimates.png`` and ``<group>_compare.png``, except the
    names in ``drop``."""
    from dz_control.plots import plot_runs
    tmp = Path(tempfile.mkdtemp(prefix='dz-figs-'))
    try:
        names = []
        for path in plot_runs(runs, tmp):
            name = f'{group}_compare.png' if path.name == 'compare.png' else path.name
            if name not in drop:
                shutil.move(str(path), out / name)
                names.append(name)
        return names
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_report(out: Path, results: dict[str, Any], extra: dict[str, Any],
                 ident: dict[str, Any], figs: Mapping[str, list[str]], timing: Mapping[str, float],
                 bag_dir: Path) -> dict[str, Any]:
    """Write ``out/REPORT.md``; returns the verdicts."""
    verdicts: dict[str, Any] = {}
    lines = [
        '# Reproduction of the three papers', '',
        'Generated by `dz-run reproduce` (`dz_control/tools/reproduce.py`); do not edit by hand. '
        'Every experiment ran in lockstep through the real plant and controller nodes (one '
        'process, DDS in between) and was recorded to an MCAP bag; the figures are read back '
        'from the bags. The robustness sweep runs offline with the batch engine (same core). '
        'Numbers: `results.json` beside this file, in the issue\'s structure; its `robustness` '
        'object also holds the sweeps, and the supplementary figures quoted below are in this '
        'report only. Verdict words: HOLDS, HOLDS PARTLY, DOES NOT HOLD, each rule stated where '
        'it is used.', '',
        f'Duration of this reproduction: **{timing["total_s"]:.0f} s** wall on a '
        f'{_cpus()}-core machine (lockstep runs {timing["ros_s"]:.0f} s, identification '
        f'{timing["identify_s"]:.0f} s, figures {timing["figures_s"]:.0f} s; the offline batch '
        f'work, {timing["offline_s"]:.0f} s, runs in a parallel worker). Bags: `{bag_dir}` '
        '(not committed).', '']
    sec, verdicts['table1'] = _pendulum_section(
        'table1', 'Paper 000, Table 1: inverted cart pendulum, PD vs PDDZ', 'cart_pendulum',
        results, extra, figs['table1'])
    lines += sec
    sec, verdicts['table2'] = _pendulum_section(
        'table2', 'Paper 000, Table 2: Furuta pendulum, PD vs PDDZ', 'furuta', results, extra,
        figs['table2'])
    lines += sec
    for key, title in (('delay_example_1', 'Paper 001, example 1 (eq. 38, tau = 0.2 s)'),
                       ('delay_example_2', 'Paper 001, example 2 (eq. 40, tau = 0.5 s)')):
        sec, verdicts[key] = _delay_section(key, title, results, extra, figs[key])
        lines += sec
    lines += ['', '![delay_norms.png](delay_norms.png)', '']
    sec, verdicts['pmsm'] = _pmsm_section(results, extra, ident, figs['pmsm'])
    lines += sec
    lines += _robust_section(results['robustness'], results, extra, ['robustness.png'])
    mismatch = {name: ex['summary_tracking_rmse'] for name, ex in extra.items()
                if 'summary_tracking_rmse' in ex and not math.isclose(
                    ex['summary_tracking_rmse'], _main_rmse(results, name), rel_tol=1e-9)}
    if mismatch:
        lines += [
            '## Known issue found while reproducing', '',
            '`run_scenario`\'s summary (what `dz-run` prints) disagrees with the bag for: '
            + ', '.join(f'{name} (summary tracking RMSE {v:.4e}, bag '
                        f'{_main_rmse(results, name):.4e})' for name, v in mismatch.items())
            + '. Cause, for the pendulums: the PD controllers publish a signal named `error` '
            '(`dz_control/controllers/pd.py`), which collides with the `error` field of '
            '`controller/analysis`; `run_scenario`\'s collector appends both, so its '
            '`samples["error"]` holds each value twice and, trimmed to N samples, covers only '
            'the first half of the run. This report reads the bags '
            '(`dz_control.analysis.load_run` takes the first `error`), so its numbers are not '
            'affected.', '']
    (out / 'REPORT.md').write_text('\n'.join(lines))
    return verdicts


def _main_rmse(results: Mapping[str, Any], name: str) -> float:
    for case in (*CASES, IDENTIFIED):
        if case.name == name:
            main = results[case.group][case.label] if case.label else results[case.group]
            return float(main.get('rmse_x', main.get('rmse', math.nan)))
    return math.nan


def _cpus() -> int:
    import os
    return os.cpu_count() or 1


# -- the command --------------------------------------------------------------------------------

def _clean(x: Any) -> Any:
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
              parallel: bool = True) -> dict[str, Any]:
    """Run everything, write ``out/REPORT.md``, ``out/results.json`` and the figures.

    Args:
        out: Report directory (created; its old PNGs are replaced).
        bag_dir: Where the bags go (must not exist).
        log: Progress printer.
        parallel: Run the offline work (:func:`offline_work`) in a worker process while the
            lockstep runs go.

    Returns:
        ``results.json``'s content.
    """
    from dz_control.fileio import write_json_atomic
    from dz_control.ros.compose import identify_deadzone
    from dz_control.scenario import load_scenario
    t_start = time.monotonic()
    if bag_dir.exists():
        raise ParameterError(f'bag directory {bag_dir} already exists: give a new one')
    bag_dir.mkdir(parents=True)
    out.mkdir(parents=True, exist_ok=True)
    pool: ProcessPoolExecutor | None = None
    future: Future[dict[str, Any]] | None = None
    if parallel:
        import multiprocessing
        # spawn, not fork: this process is about to start DDS threads.
        pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context('spawn'))
        future = pool.submit(offline_work)
    try:
        results: dict[str, Any] = {'table1': {}, 'table2': {}, 'pmsm': {}}
        extra: dict[str, Any] = {}
        runs: dict[str, Any] = {}
        t_ros = time.monotonic()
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
        truth = {k: float(sections['plant'][f'deadzone.{k}']) for k in _ESTIMATES}
        sections['controller'].update(load_scenario(params_file)['controller'])
        ident = {'fit': {k: float(getattr(fit, k)) for k in _ESTIMATES},
                 'ci': {k: [float(x) for x in fit.ci[k]] for k in _ESTIMATES},
                 'truth': truth, 'r_squared': float(fit.r_squared), 'wall_s': identify_s}
        log(f'  identification     {identify_s:5.1f} s  '
            + ', '.join(f'{k} = {v:.5g}' for k, v in ident['fit'].items()))
        t_c4 = time.monotonic()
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
            key: _figures([runs[f'{key}_PD'], runs[f'{key}_PDDZ']], key, out)
            for key in ('table1', 'table2')}
        for key in ('delay_example_1', 'delay_example_2'):
            figs[key] = _figures([runs[key]], key, out)
        figs['pmsm'] = _figures([runs['pmsm_C2'], runs['pmsm_C4']], 'pmsm', out,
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
        check_offline(off, run.position[_window(run, 10.0)[1]])
        extra[f'{key}_offline'] = off
    rob = offline['robustness']
    t_fig = time.monotonic()
    _plot_curves(rob, offline['delay'], out)
    figures_s += time.monotonic() - t_fig
    results['robustness'] = _strip_walls(rob)
    order = ('table1', 'table2', 'delay_example_1', 'delay_example_2', 'pmsm', 'robustness')
    results = _clean({k: results[k] for k in order})
    timing = {'total_s': time.monotonic() - t_start, 'ros_s': ros_s, 'identify_s': identify_s,
              'offline_s': offline['wall_s'], 'figures_s': figures_s}
    write_report(out, results, _clean(extra), ident, figs, timing, bag_dir)
    write_json_atomic(out / 'results.json', results)
    return results


def _short(main: Mapping[str, float]) -> str:
    return ', '.join(f'{k} {v:.4g}' for k, v in main.items())


def format_tables(results: Mapping[str, Any]) -> str:
    """The two pendulum tables and the C1-C4 table, as plain text."""
    lines = []
    for key, title in (('table1', 'Table 1 (cart pendulum)'), ('table2', 'Table 2 (Furuta)')):
        pub, ours = PUBLISHED[key], results[key]
        lines.append(f'{title:<26}{"RMSE x PD":>12}{"RMSE u PD":>11}{"RMSE x PDDZ":>13}'
                     f'{"RMSE u PDDZ":>13}')
        for lab, src in (('  paper', pub), ('  ours', ours)):
            lines.append(f'{lab:<26}{src["PD"]["rmse_x"]:>12.4e}{src["PD"]["rmse_u"]:>11.4f}'
                         f'{src["PDDZ"]["rmse_x"]:>13.4e}{src["PDDZ"]["rmse_u"]:>13.4f}')
    lines.append(f'{"PMSM":<26}{"rmse":>12}{"max_error":>11}{"tv_command":>13}{"chattering":>13}')
    for case, m in results['pmsm'].items():
        lines.append(f'  {case:<24}{m["rmse"]:>12.4e}{m["max_error"]:>11.3e}'
                     f'{m["tv_command"]:>13.2f}{m["chattering"]:>13.1f}')
    for key in ('delay_example_1', 'delay_example_2'):
        m = results[key]
        lines.append(f'{key:<26} max ||x|| {m["max_norm"]:.4f}, final ||x|| '
                     f'{m["final_norm"]:.3e}')
    return '\n'.join(lines)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='dz-run reproduce', description=__doc__.split('\n\n')[0])
    p.add_argument('--out', type=Path, default=Path('docs/reproduction'),
                   help='report directory (REPORT.md, results.json, PNGs); docs/reproduction')
    p.add_argument('--bags', type=Path, default=None,
                   help='bag directory, must not exist (default bags/reproduce-<UTC>)')
    p.add_argument('--serial', action='store_true',
                   help='run the robustness sweep after the lockstep runs, not in parallel')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``dz-run reproduce`` (arguments after ``reproduce``). Returns the exit code."""
    from dz_control.errors import DzControlError, RunError
    args = _parser().parse_args(argv)
    stamp = datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    bag_dir = args.bags if args.bags is not None else Path('bags') / f'reproduce-{stamp}'
    t0 = time.monotonic()
    print(f'dz-run reproduce: report in {args.out}/, bags in {bag_dir}/')
    try:
        results = reproduce(args.out, bag_dir, parallel=not args.serial)
    except ParameterError as err:
        print(f'dz-run reproduce: invalid parameter: {err}', file=sys.stderr)
        return 2
    except RunError as err:
        print(f'dz-run reproduce: run failed: {err}', file=sys.stderr)
        return 1
    except (DzControlError, OSError) as err:
        print(f'dz-run reproduce: {type(err).__name__}: {err}', file=sys.stderr)
        return 1
    print(format_tables(results))
    print(f'wrote {args.out / "REPORT.md"}, {args.out / "results.json"} and figures')
    print(f'reproduction took {time.monotonic() - t0:.1f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
