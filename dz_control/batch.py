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

import copy
import dataclasses
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dz_control.config import build_control_law
from dz_control.controllers import MeasuredState
from dz_control.inverse import DeadZoneEstimate, apply_inverse
from dz_control.metrics import RunningSummary
from dz_plant.config import build_plant
from dz_plant.deadzone import DeadZone, deadzone_output
from dz_plant.errors import ParameterError
from dz_plant.integrator import DelayBuffer, rk4_step
from dz_plant.models.base import validate_params
from dz_plant.sensors import quantize

__all__ = ['BATCH_CONTROLLERS', 'BatchResult', 'METRIC_KEYS', 'simulate_batch']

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
