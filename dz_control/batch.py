"""Batch engine: ``N`` offline closed-loop runs at once, vectorized over a leading axis (issue 7).

:func:`simulate_batch` runs the loop of :func:`dz_control.scenario.simulate` for ``N`` runs with
the *same core functions*: the plant model's ``dynamics`` (which accepts ``(N, n_states)``),
:func:`~dz_plant.integrator.rk4_step`, :func:`~dz_plant.deadzone.deadzone_output`,
:meth:`~dz_plant.sensors.Dac.convert`, :func:`~dz_plant.sensors.quantize`,
:func:`~dz_control.inverse.apply_inverse` and the controller's own ``step`` (ARC/AFRC and
PD/PDDZ accept a batch axis). The sample ordering is the plant's: measure state ``k``, compute
the command, hold it over ``[t_k, t_{k+1})``. With ``N = 1`` and no variations it reproduces
``simulate`` bit for bit (``test/unit/test_batch.py``).

Variations: ``variations`` maps a flat parameter name, prefixed by the node section it belongs
to, to an array of ``N`` values, one per run:

* ``plant.physics.<field>`` (float fields of the model's parameters, e.g.
  ``plant.physics.inertia``, ``plant.physics.coulomb_friction``), ``plant.deadzone.<field>``
  (the *true* dead-zone), ``plant.sensors.seed``, ``plant.sensors.torque_noise_std``;
* ``controller.deadzone.<field>`` (the controller's *estimates* used by the inverse),
  ``controller.k_dz`` and ``controller.gains.<field>`` (scalar gains).

The prefixes are those of ``dz-run --set NODE.PARAM=VALUE``. Every run's parameters are
validated as a single run's would be (the dataclasses are built per run), so a bad value fails
with the same :class:`~dz_plant.errors.ParameterError` naming the parameter and the run index.

Sensor noise: run ``i`` draws its torque-sensor noise from ``default_rng(seed_i)`` exactly as a
single run with ``sensors.seed = seed_i`` does; ``seed_i = sensors.seed + i`` unless
``plant.sensors.seed`` is varied. The noise only enters the torque reading, which no controller
reads, so it is drawn only when traces are recorded.

A run whose command stops being finite (diverged) has ``diverged[i] = True`` and NaN figures;
``simulate`` would raise there (the plant rejects a non-finite command).
"""
from __future__ import annotations

import argparse
import copy
import dataclasses
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dz_control.config import build_control_law
from dz_control.controllers import MeasuredState
from dz_control.inverse import DeadZoneEstimate, apply_inverse
from dz_control.metrics import RunningSummary
from dz_control.scenario import apply_overrides, load_scenario
from dz_plant.config import build_plant
from dz_plant.deadzone import DeadZone, deadzone_output
from dz_plant.errors import ParameterError
from dz_plant.integrator import DelayBuffer, rk4_step
from dz_plant.models.base import validate_params
from dz_plant.sensors import quantize

__all__ = ['BATCH_CONTROLLERS', 'BatchResult', 'Distribution', 'SweepResult', 'main_sweep',
           'parse_distribution', 'simulate_batch', 'sweep']

#: Controllers whose ``step`` accepts a leading batch axis.
BATCH_CONTROLLERS = ('afrc', 'arc', 'pd_gravity', 'pddz')

#: Per-run figures of :class:`BatchResult.metrics` (as :func:`dz_control.metrics.summarize`).
METRIC_KEYS = ('tracking_rmse', 'max_error', 'final_error', 'control_rmse', 'tv_command',
               'chattering')

_TRACE_KEYS = ('error', 'effort', 'voltage', 'applied_voltage', 'torque', 'reference')


@dataclass
class BatchResult:
    """What :func:`simulate_batch` produced.

    Attributes:
        n: Number of runs.
        metrics: Per-run figures, each of shape ``(n,)``: tracking RMSE (eq. 27, rad or m),
            max and final error, control RMSE (N m or N), command total variation (V) and
            chattering index (1/s), NaN for a diverged run.
        diverged: ``(n,)`` bool, True where the command stopped being finite.
        variations: The per-run parameter values used, ``(n,)`` each.
        wall_s: Wall-clock time of the loop (s).
        samples: Samples per run.
        duration_s: Sim time per run (s).
        traces: With ``traces=True``: ``t`` ``(K,)`` and ``error``, ``effort``, ``voltage``,
            ``applied_voltage``, ``torque``, ``reference`` ``(n, K)``, ``position``,
            ``velocity`` ``(n, K, n_joints)``, ``true_state`` ``(n, K, n_states)``.
    """

    n: int
    metrics: dict[str, NDArray[np.float64]]
    diverged: NDArray[np.bool_]
    variations: dict[str, NDArray[np.float64]]
    wall_s: float
    samples: int
    duration_s: float
    traces: dict[str, NDArray[np.float64]] | None = None

    @property
    def run_seconds_per_s(self) -> float:
        """Simulated run-seconds per wall-clock second."""
        return self.n * self.duration_s / self.wall_s if self.wall_s > 0 else math.inf


# -- batched parameter objects --------------------------------------------------------------

def _batched(obj: Any, values: Mapping[str, NDArray[np.float64]]) -> Any:
    """A copy of the frozen dataclass ``obj`` with some fields replaced by per-run arrays.

    The dataclasses validate scalars in ``__post_init__``; the per-run values were validated one
    run at a time already (:func:`_validate_runs`), so the copy is made without re-running it.
    """
    if not values:
        return obj
    out = copy.copy(obj)
    for name, value in values.items():
        object.__setattr__(out, name, value)
    return out


def _run_values(values: Mapping[str, NDArray[np.float64]], i: int) -> dict[str, Any]:
    return {k: v[i].item() for k, v in values.items()}


def _validate_runs(kind: str, obj: Any, values: Mapping[str, NDArray[np.float64]], n: int,
                   prefix: str, check: Any = None) -> None:
    """Build ``obj`` with each run's values, so each run is checked like a single run."""
    if not values:
        return
    for i in range(n):
        try:
            one = dataclasses.replace(obj, **_run_values(values, i))
            if check is not None:
                check(one, prefix)
        except ParameterError as err:
            raise ParameterError(f'{kind} run {i}: {err}') from None
        except TypeError as err:
            raise ParameterError(f'{kind} run {i}: {err}') from None


def _split_variations(variations: Mapping[str, ArrayLike] | None,
                      n: int | None) -> tuple[int, dict[str, NDArray[np.float64]]]:
    out: dict[str, NDArray[np.float64]] = {}
    for key, value in (variations or {}).items():
        arr = np.asarray(value, dtype=float)
        if arr.ndim != 1:
            raise ParameterError(f'variation {key} must be a 1-D array of per-run values')
        if not np.all(np.isfinite(arr)):
            raise ParameterError(f'variation {key} must be finite')
        out[key] = arr
    sizes = {len(v) for v in out.values()}
    if n is not None:
        sizes.add(int(n))
    if len(sizes) > 1:
        raise ParameterError(
            f'variations must all have the same length (and match n): got {sorted(sizes)}')
    count = sizes.pop() if sizes else 1
    if count < 1:
        raise ParameterError(f'a batch needs at least one run, got {count}')
    return count, out


def _section(values: Mapping[str, NDArray[np.float64]], prefix: str) -> dict[str, Any]:
    return {k[len(prefix):]: v for k, v in values.items() if k.startswith(prefix)}


# -- the engine ------------------------------------------------------------------------------

def simulate_batch(plant_params: Mapping[str, Any], controller_params: Mapping[str, Any],
                   duration_s: float, variations: Mapping[str, ArrayLike] | None = None, *,
                   n: int | None = None, traces: bool = False) -> BatchResult:
    """Run ``N`` closed loops offline for ``duration_s`` of sim time each, vectorized.

    Args:
        plant_params: Flat plant parameters (``plant`` section of a scenario), shared by all runs.
        controller_params: Flat controller parameters (``controller`` section).
        duration_s: Sim time per run (s); ``round(duration_s * rate_hz)`` samples.
        variations: Per-run values, keyed ``plant.<param>`` or ``controller.<param>`` (module
            docstring), each of shape ``(N,)``.
        n: Number of runs when nothing varies (identical runs apart from the noise seeds);
            otherwise it must equal the variations' length.
        traces: Record every sample of every run (memory ``~ 10 N K`` floats).

    Returns:
        The per-run figures (and traces).

    Raises:
        ParameterError: for an unknown or unsupported variation key, a controller without batch
            support, or a run whose parameters a single run would reject.
    """
    count, var = _split_variations(variations, n)
    unknown = [k for k in var if not k.startswith(('plant.', 'controller.'))]
    if unknown:
        raise ParameterError(
            f'variation keys must start with plant. or controller., got {", ".join(unknown)}')
    cfg, sim = build_plant(plant_params)
    law, resolved = build_control_law(controller_params)
    if resolved['controller'] not in BATCH_CONTROLLERS:
        raise ParameterError(
            f'controller {resolved["controller"]} has no batch support; batch-capable: '
            f'{", ".join(BATCH_CONTROLLERS)}')

    plant_var = _section(var, 'plant.')
    ctrl_var = _section(var, 'controller.')
    physics = _section(plant_var, 'physics.')
    truth = _section(plant_var, 'deadzone.')
    sensors = _section(plant_var, 'sensors.')
    estimate_var = _section(ctrl_var, 'deadzone.')
    gains = _section(ctrl_var, 'gains.')
    k_dz_var = ctrl_var.pop('k_dz', None)
    rest = (set(plant_var) - {f'physics.{k}' for k in physics} - {f'deadzone.{k}' for k in truth}
            - {f'sensors.{k}' for k in sensors})
    rest |= {f'controller.{k}' for k in ctrl_var if not k.startswith(('deadzone.', 'gains.'))}
    bad_sensors = set(sensors) - {'seed', 'torque_noise_std'}
    if rest or bad_sensors:
        raise ParameterError(
            'unsupported variation(s): '
            f'{", ".join(sorted(rest | {f"plant.sensors.{k}" for k in bad_sensors}))}; '
            'per run: plant.physics.*, plant.deadzone.*, plant.sensors.seed, '
            'plant.sensors.torque_noise_std, controller.deadzone.*, controller.k_dz, '
            'controller.gains.* (scalar gains)')

    model = sim.model
    _validate_runs('plant', model.params, physics, count, 'physics', validate_params)
    _validate_runs('plant', sim.deadzone, truth, count, 'deadzone')
    _validate_runs('controller', law.estimate, estimate_var, count, 'deadzone')
    ctrl = law.controller
    _validate_runs('controller', ctrl.params, gains, count, 'gains', validate_params)
    if k_dz_var is not None and not np.all(k_dz_var > 0.0):
        raise ParameterError('controller.k_dz must be > 0 in every run')
    if 'torque_noise_std' in sensors and np.any(sensors['torque_noise_std'] < 0.0):
        raise ParameterError('plant.sensors.torque_noise_std must be >= 0 in every run')

    if physics:
        model = copy.copy(model)
        model.params = _batched(model.params, physics)
        _check_batched_model(model, count, physics)
    deadzone = _batched(sim.deadzone, truth)
    estimate: DeadZoneEstimate = _batched(law.estimate, estimate_var)
    k_dz: Any = law.k_dz if k_dz_var is None else k_dz_var
    if gains:
        ctrl.params = _batched(ctrl.params, gains)
    ctrl.reset()

    seeds = sensors.get('seed')
    seeds = (np.arange(count) + sim.sensors.seed) if seeds is None else seeds.astype(np.int64)
    noise_std = np.broadcast_to(sensors.get('torque_noise_std', sim.sensors.torque_noise_std),
                                (count,))
    return _run(cfg.rate_hz, sim, model, deadzone, law, ctrl, estimate, k_dz, duration_s, count,
                var, seeds, noise_std, traces)


def _check_batched_model(model: Any, count: int, physics: Mapping[str, Any]) -> None:
    # A model whose terms do not broadcast a per-run field (e.g. a damping vector built with
    # np.array([...])) gives a wrongly shaped derivative; refuse rather than mix runs up.
    x = np.broadcast_to(model.default_initial_state(), (count, model.n_states))
    try:
        with np.errstate(all='ignore'):
            dx = np.asarray(model.dynamics(0.0, x, np.zeros(count)))
        ok = dx.shape == x.shape
    except (ValueError, IndexError):
        ok = False
    if not ok:
        raise ParameterError(
            f'model {model.name}: {", ".join("plant.physics." + k for k in physics)} cannot vary '
            'per run (its dynamics do not broadcast them); vary another parameter')


def _time_varying(deadzone: DeadZone) -> bool:
    amps = (deadzone.m_p_amp, deadzone.b_p_amp, deadzone.m_n_amp, deadzone.b_n_amp)
    return any(np.any(np.asarray(a) != 0.0) for a in amps)


def _run(rate_hz: float, sim: Any, model: Any, deadzone: DeadZone, law: Any, ctrl: Any,
         estimate: DeadZoneEstimate, k_dz: Any, duration_s: float, count: int,
         var: dict[str, NDArray[np.float64]], seeds: NDArray[np.int64],
         noise_std: NDArray[np.float64], traces: bool) -> BatchResult:
    dt = sim.dt
    substeps = sim.substeps
    h = dt / substeps
    k_samples = int(round(duration_s * rate_hz))
    dac = sim.dac
    quantum = sim._quantum  # the plant's encoder quanta per joint, shape (n_joints,)
    regulated = law.regulated_joint
    varying = _time_varying(deadzone)
    if varying:
        def torque(v: NDArray[np.float64], t: float) -> NDArray[np.float64]:
            return deadzone_output(v, *DeadZone.parameters_at(deadzone, t))
    else:
        def torque(v: NDArray[np.float64], t: float) -> NDArray[np.float64]:
            return deadzone_output(v, deadzone.m_p, deadzone.b_p, deadzone.m_n, deadzone.b_n)

    x = np.broadcast_to(sim._x0, (count, model.n_states)).copy()
    history: DelayBuffer | None = None
    zero = np.zeros(count)
    if model.delay_s > 0.0:
        history = DelayBuffer(model.delay_s, h, x)
        history.push(x, model.dynamics(0.0, x, zero, history.read(0.0)))
    prev_position = quantize(model.joint_positions(x), quantum)
    velocity = np.zeros_like(prev_position)
    voltage = np.zeros(count)
    effort = np.zeros(count)
    summary = RunningSummary(count, dt)
    alive = np.ones(count, dtype=bool)
    rec: dict[str, list[Any]] = {k: [] for k in ('t',) + _TRACE_KEYS + (
        'position', 'velocity', 'true_state')}
    noise_block = None
    rngs = [np.random.default_rng(int(s)) for s in seeds] if traces else []
    block = 1024

    start = time.perf_counter()
    with np.errstate(invalid='ignore', over='ignore'):
        for k in range(k_samples):
            t = k * dt
            ref = law.reference.sample(t)
            u = np.asarray(ctrl.step(MeasuredState(t, prev_position, velocity), ref, dt),
                           dtype=float)
            v = np.asarray(apply_inverse(law.inverse, u, estimate, k_dz), dtype=float)
            error = prev_position[:, regulated] - ref.position
            summary.update(error, u, v)
            finite = np.isfinite(v)
            if not finite.all():
                alive &= finite
                v = np.where(finite, v, 0.0)
            if traces:
                if k % block == 0:
                    # One call per run and block: the stream equals a single run's per-sample
                    # draws from default_rng(seed) (Generator.normal draws element by element).
                    size = min(block, k_samples - k)
                    noise_block = np.stack([
                        r.normal(0.0, s, size) if s > 0.0 else np.zeros(size)
                        for r, s in zip(rngs, noise_std)])
                assert noise_block is not None
                rec['t'].append(t)
                rec['error'].append(error)
                rec['effort'].append(u)
                rec['voltage'].append(v)
                rec['applied_voltage'].append(voltage)
                rec['torque'].append(effort + noise_block[:, k % block])
                rec['reference'].append(np.full(count, ref.position))
                rec['position'].append(prev_position)
                rec['velocity'].append(velocity)
                rec['true_state'].append(x.copy())

            # -- plant: the ordering of PlantSimulator.step --
            voltage, _ = dac.convert(v)
            for i in range(substeps):
                ts = t + i * h
                if history is not None:
                    hist = history

                    def f(s: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
                        return model.dynamics(s, y, torque(voltage, s), hist.read(s))
                elif varying:
                    def f(s: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
                        return model.dynamics(s, y, torque(voltage, s))
                else:
                    held = torque(voltage, ts)  # the held command gives a constant torque

                    def f(s: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
                        return model.dynamics(s, y, held)
                x = rk4_step(f, ts, x, h)
                if history is not None:
                    history.push(x, model.dynamics(ts + h, x, torque(voltage, ts + h),
                                                   history.read(ts + h)))
            effort = torque(voltage, (k + 1) * dt)
            position = quantize(model.joint_positions(x), quantum)
            velocity = (position - prev_position) / dt
            prev_position = position
    wall = time.perf_counter() - start

    metrics = summary.result()
    for key in metrics:
        metrics[key] = np.where(alive, metrics[key], np.nan)
    trace_out = None
    if traces:
        trace_out = {'t': np.asarray(rec.pop('t'), dtype=float)}
        for key, rows in rec.items():
            # Rows are (N, ...) per sample; runs first: (N, K, ...).
            trace_out[key] = np.moveaxis(np.asarray(rows, dtype=float).reshape(
                (k_samples, count) + np.shape(rows[0])[1:] if rows else (0, count)), 0, 1)
    return BatchResult(n=count, metrics=metrics, diverged=~alive, variations=var, wall_s=wall,
                       samples=k_samples, duration_s=k_samples * dt, traces=trace_out)


# -- Monte Carlo ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Distribution:
    """A per-run parameter distribution.

    Kinds (``a``, ``b`` their two numbers):

    * ``uniform``: ``U(a, b)`` in the parameter's units;
    * ``normal``: ``N(a, b^2)`` (mean ``a``, standard deviation ``b``);
    * ``rel``: ``nominal * (1 + U(a, b))``, e.g. ``rel:-0.2:0.2`` is the nominal value +-20 %;
    * ``relnormal``: ``nominal * (1 + N(a, b^2))``.
    """

    kind: str
    a: float
    b: float

    KINDS = ('uniform', 'normal', 'rel', 'relnormal')

    def __post_init__(self) -> None:
        if self.kind not in self.KINDS:
            raise ParameterError(
                f'distribution kind must be one of {", ".join(self.KINDS)}, got {self.kind!r}')
        if not (math.isfinite(self.a) and math.isfinite(self.b)):
            raise ParameterError(f'distribution {self.kind} needs finite numbers')
        if self.kind in ('uniform', 'rel') and not self.a <= self.b:
            raise ParameterError(f'{self.kind}:{self.a}:{self.b} needs low <= high')
        if self.kind in ('normal', 'relnormal') and self.b < 0.0:
            raise ParameterError(f'{self.kind} standard deviation must be >= 0, got {self.b}')

    def sample(self, rng: np.random.Generator, n: int, nominal: float) -> NDArray[np.float64]:
        """``n`` draws; ``nominal`` is the scenario's value (used by the relative kinds)."""
        if self.kind == 'uniform':
            return rng.uniform(self.a, self.b, n)
        if self.kind == 'normal':
            return rng.normal(self.a, self.b, n)
        if self.kind == 'rel':
            return nominal * (1.0 + rng.uniform(self.a, self.b, n))
        return nominal * (1.0 + rng.normal(self.a, self.b, n))

    def __str__(self) -> str:
        return f'{self.kind}:{self.a:g}:{self.b:g}'


def parse_distribution(text: str) -> Distribution:
    """Parse ``KIND:A:B`` (``uniform:0.04:0.05``, ``rel:-0.2:0.2``, ``normal:0.045:0.002``)."""
    parts = text.split(':')
    if len(parts) != 3:
        raise ParameterError(f'distribution must be KIND:A:B, got {text!r}')
    try:
        a, b = float(parts[1]), float(parts[2])
    except ValueError:
        raise ParameterError(f'distribution {text!r}: A and B must be numbers') from None
    return Distribution(parts[0], a, b)


#: Presets of the robustness sweep: parameter groups varied by a relative uniform error.
PRESETS: dict[str, tuple[str, ...]] = {
    'deadzone_error': ('controller.deadzone.m_p', 'controller.deadzone.b_p',
                       'controller.deadzone.m_n', 'controller.deadzone.b_n'),
    'inertia_error': ('plant.physics.inertia',),
    'friction_error': ('plant.physics.coulomb_friction', 'plant.physics.static_friction'),
}


@dataclass
class SweepResult:
    """A Monte Carlo sweep: the draws, the per-run figures and their distribution.

    Attributes:
        scenario: Scenario name or file.
        n: Runs.
        seed: Seed of the parameter draws (run ``i`` also uses ``sensors.seed + i``).
        duration_s: Sim time per run (s).
        distributions: The distributions, by parameter key (as text).
        draws: Per-run parameter values, ``(n,)`` each.
        metrics: Per-run figures, ``(n,)`` each (NaN for a diverged run).
        diverged: ``(n,)`` bool.
        stats: Per figure: ``median``, ``p5``, ``p95``, ``max``, ``mean`` over the runs that
            did not diverge.
        wall_s: Wall-clock time of the batches (s).
    """

    scenario: str
    n: int
    seed: int
    duration_s: float
    distributions: dict[str, str]
    draws: dict[str, NDArray[np.float64]]
    metrics: dict[str, NDArray[np.float64]]
    diverged: NDArray[np.bool_]
    stats: dict[str, dict[str, float]] = field(default_factory=dict)
    wall_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        """JSON-ready summary (per-run arrays included as lists)."""
        return {
            'scenario': self.scenario, 'n': self.n, 'seed': self.seed,
            'duration_s': self.duration_s, 'distributions': self.distributions,
            'diverged': int(np.count_nonzero(self.diverged)), 'stats': self.stats,
            'wall_s': self.wall_s,
            'runs': {'draws': {k: v.tolist() for k, v in self.draws.items()},
                     'metrics': {k: [None if not math.isfinite(x) else x for x in v.tolist()]
                                 for k, v in self.metrics.items()}},
        }

    def table(self) -> str:
        """The distribution of the figures as a text table."""
        lines = [f'sweep {self.scenario}: {self.n} runs x {self.duration_s:g} s, seed {self.seed}, '
                 f'{int(np.count_nonzero(self.diverged))} diverged, {self.wall_s:.1f} s wall']
        for key, dist in self.distributions.items():
            lines.append(f'  {key} ~ {dist}')
        lines.append(f'{"figure":<16}{"median":>12}{"p5":>12}{"p95":>12}{"max":>12}')
        for key, st in self.stats.items():
            lines.append(f'{key:<16}' + ''.join(f'{st[c]:>12.4g}'
                                                for c in ('median', 'p5', 'p95', 'max')))
        return '\n'.join(lines)


def _nominal(sections: Mapping[str, Mapping[str, Any]], key: str) -> float:
    from dz_control.config import controller_defaults
    from dz_plant.config import plant_defaults
    node, _, name = key.partition('.')
    section = sections.get(node, {})
    if name in section:
        return float(section[name])
    if node == 'plant':
        specs = plant_defaults(section.get('model', 'pmsm'))
    else:
        specs = controller_defaults(section.get('controller', 'afrc'))
    if name not in specs:
        raise ParameterError(f'unknown parameter {key}')
    return float(specs[name].default)


def _stats(values: NDArray[np.float64]) -> dict[str, float]:
    ok = values[np.isfinite(values)]
    if not ok.size:
        return {k: math.nan for k in ('median', 'p5', 'p95', 'max', 'mean')}
    p5, med, p95 = np.percentile(ok, [5.0, 50.0, 95.0])
    return {'median': float(med), 'p5': float(p5), 'p95': float(p95),
            'max': float(ok.max()), 'mean': float(ok.mean())}


def sweep(scenario: str | Mapping[str, Mapping[str, Any]],
          distributions: Mapping[str, Distribution | str], n: int, seed: int = 0, *,
          duration_s: float | None = None, chunk: int = 1000) -> SweepResult:
    """Monte Carlo of a scenario over parameter distributions, through :func:`simulate_batch`.

    Args:
        scenario: Scenario name/path, or its sections (``{'plant': {...}, 'controller': {...},
            'run': {...}}``, e.g. after overrides).
        distributions: Per parameter key (``plant.physics.inertia``,
            ``controller.deadzone.m_p``...), a :class:`Distribution` or its text.
        n: Number of runs, >= 1.
        seed: Seed of the parameter draws; keys are drawn in sorted order, so a sweep is
            reproducible from ``(scenario, distributions, n, seed)``.
        duration_s: Sim time per run (s); default the scenario's ``run.duration_s`` (10 s).
        chunk: Runs per batch (bounds the memory; the draws do not depend on it).

    Returns:
        The draws, per-run figures and their distribution (median, p5, p95, max).
    """
    name = scenario if isinstance(scenario, str) else '<sections>'
    sections = load_scenario(scenario) if isinstance(scenario, str) else scenario
    if n < 1:
        raise ParameterError(f'sweep needs n >= 1, got {n}')
    if chunk < 1:
        raise ParameterError(f'chunk must be >= 1, got {chunk}')
    if duration_s is None:
        duration_s = float(sections.get('run', {}).get('duration_s', 10.0))
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ParameterError(f'duration must be > 0, got {duration_s}')
    dists = {k: parse_distribution(v) if isinstance(v, str) else v
             for k, v in distributions.items()}
    rng = np.random.default_rng(seed)
    draws = {key: dists[key].sample(rng, n, _nominal(sections, key)) for key in sorted(dists)}
    plant = dict(sections.get('plant', {}))
    base_seed = int(plant.get('sensors.seed', 0))
    metrics: dict[str, list[NDArray[np.float64]]] = {k: [] for k in METRIC_KEYS}
    diverged: list[NDArray[np.bool_]] = []
    wall = 0.0
    for lo in range(0, n, chunk):
        hi = min(n, lo + chunk)
        var = {k: v[lo:hi] for k, v in draws.items()}
        var.setdefault('plant.sensors.seed', np.arange(lo, hi, dtype=float) + base_seed)
        res = simulate_batch(plant, sections.get('controller', {}), duration_s, var)
        wall += res.wall_s
        for k in METRIC_KEYS:
            metrics[k].append(res.metrics[k])
        diverged.append(res.diverged)
    out = SweepResult(scenario=name, n=n, seed=seed, duration_s=duration_s,
                      distributions={k: str(dists[k]) for k in sorted(dists)}, draws=draws,
                      metrics={k: np.concatenate(v) for k, v in metrics.items()},
                      diverged=np.concatenate(diverged), wall_s=wall)
    out.stats = {k: _stats(v) for k, v in out.metrics.items()}
    return out


def _sweep_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='dz-run sweep',
        description='Monte Carlo of a scenario over parameter distributions (offline, no ROS): '
                    'N runs vectorized by the batch engine; prints the distribution of the '
                    'tracking RMSE and the other run figures (median, p5, p95, max).')
    p.add_argument('scenario', nargs='?', default='pmsm', help='scenario name or file (pmsm)')
    p.add_argument('-n', '--runs', type=int, default=1000, help='number of runs (1000)')
    p.add_argument('--seed', type=int, default=0, help='seed of the parameter draws (0)')
    p.add_argument('--duration', type=float, default=None,
                   help='sim time per run (s); default the scenario run.duration_s')
    p.add_argument('--controller', default=None, help='override the controller (afrc, arc, ...)')
    p.add_argument('--inverse', default=None, help='override the inverse (none, nonsmooth, smooth)')
    p.add_argument('--set', action='append', metavar='NODE.PARAM=VALUE',
                   help='override a parameter of the plant/controller/run section (repeatable)')
    p.add_argument('--vary', action='append', metavar='KEY=KIND:A:B',
                   help='a parameter distribution, e.g. plant.physics.inertia=rel:-0.2:0.2 or '
                        'controller.deadzone.b_p=uniform:0.06:0.1; kinds uniform, normal, rel '
                        '(nominal*(1+U(A,B))), relnormal (repeatable)')
    for preset, keys in PRESETS.items():
        p.add_argument(f'--{preset.replace("_", "-")}', type=float, default=None,
                       metavar='FRAC', help=f'relative uniform error +-FRAC on {", ".join(keys)}')
    p.add_argument('--chunk', type=int, default=1000, help='runs per batch (1000)')
    p.add_argument('--json', default=None, metavar='PATH', help='write the result as JSON')
    return p


def main_sweep(argv: Sequence[str] | None = None) -> int:
    """``dz-run sweep`` (arguments after ``sweep``): see ``dz-run sweep --help``.

    ``argv``: ``[SCENARIO] [-n N] [--seed S] [--duration T] [--controller C] [--inverse I]
    [--set NODE.PARAM=VALUE]... [--vary KEY=KIND:A:B]... [--deadzone-error F]
    [--inertia-error F] [--friction-error F] [--chunk M] [--json PATH]``. With no distribution
    given, ``--deadzone-error 0.2`` is used (the estimates +-20 %). Returns the exit code
    (0, or 2 for invalid parameters, reported on stderr).
    """
    from dz_control.run import write_json_atomic
    args = _sweep_parser().parse_args(argv)
    try:
        sections = {k: dict(v) for k, v in load_scenario(args.scenario).items()}
        apply_overrides(sections, controller=args.controller, inverse=args.inverse,
                        sets=args.set or [])
        dists: dict[str, Distribution] = {}
        for preset, keys in PRESETS.items():
            frac = getattr(args, preset)
            if frac is not None:
                for key in keys:
                    dists[key] = Distribution('rel', -frac, frac)
        for item in args.vary or []:
            key, sep, spec = item.partition('=')
            if not sep:
                raise ParameterError(f'--vary expects KEY=KIND:A:B, got {item!r}')
            dists[key] = parse_distribution(spec)
        if not dists:
            dists = {k: Distribution('rel', -0.2, 0.2) for k in PRESETS['deadzone_error']}
        result = sweep(sections, dists, args.runs, args.seed, duration_s=args.duration,
                       chunk=args.chunk)
    except ParameterError as err:
        print(f'dz-run sweep: {err}', file=sys.stderr)
        return 2
    result.scenario = args.scenario
    print(result.table())
    if args.json:
        write_json_atomic(args.json, result.to_json())
        print(f'wrote {args.json}')
    return 0
