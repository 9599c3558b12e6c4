"""Batch engine: ``N`` offline closed-loop runs of one scenario with per-run parameters.

:func:`simulate_batch` is a loop over runs and nothing else: each run is built from its own
parameters exactly as a single run is (:func:`~dz_plant.config.build_plant`,
:func:`~dz_control.config.build_control_law`, so every run is validated like a single run and a
bad value fails naming the parameter and the run index), then runs the one sample loop,
:func:`dz_control.simulate.closed_loop`. With ``N = 1`` and no variations it is
:func:`~dz_control.simulate.simulate`, bit for bit (``test/unit/test_batch.py``); its figures are
:func:`dz_control.metrics.summarize` of each run.

Variations: ``variations`` maps a flat parameter name, prefixed by the node section it belongs
to, to an array of ``N`` values, one per run: ``plant.physics.<field>``, ``plant.deadzone.<field>``
(the *true* dead-zone), ``plant.sensors.<field>``, ``controller.deadzone.<field>`` (the
controller's *estimates*), ``controller.k_dz``, ``controller.gains.<field>`` (scalar gains)...
any numeric parameter except those that change what a run is (:data:`FIXED`). The prefixes are
those of ``dz-run --set NODE.PARAM=VALUE``.

Sensor noise: run ``i`` uses ``sensors.seed + i`` unless ``plant.sensors.seed`` is varied, so
its torque-sensor noise is that of a single run with that seed.

A run whose command stops being finite (diverged) has ``diverged[i] = True`` and NaN figures;
the plant node would reject that command.
"""
from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from dz_control.config import ControlLaw, build_control_law
from dz_control.kernels.metrics import SUMMARY
from dz_control.kernels.loop import BASE_COLUMNS, DIVERGED, PLANT_FAILED
from dz_control.metrics import summarize
from dz_control.simulate import Trace, closed_loop, record_width, trace_from_record
from dz_plant.config import build_plant
from dz_plant.errors import ParameterError, SimulationError
from dz_plant.simulator import PlantSimulator

__all__ = ['FIXED', 'METRIC_KEYS', 'BatchResult', 'simulate_batch']

#: Per-run figures of :class:`BatchResult.metrics` (as :func:`dz_control.metrics.summarize`).
METRIC_KEYS = SUMMARY

#: Parameters a batch cannot vary per run: they change the length or the kind of a run.
FIXED = ('plant.rate_hz', 'plant.model', 'plant.clock_mode', 'plant.initial_state',
         'controller.controller', 'controller.model', 'controller.inverse',
         'controller.regulated_joint')

#: Runs run in parallel at once with traces (bounds the record memory: 256 runs x 20,000
#: samples x 3 columns is 123 MB); without traces each thread reuses one record and every run
#: goes in one call.
GROUP = 256

_TRACE_KEYS = ('error', 'effort', 'voltage', 'applied_voltage', 'torque', 'reference',
               'position', 'velocity', 'true_state')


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
        compiled: True when every run ran in the compiled batch loop (a built-in law, or a
            plug-in with a kernel), False when they ran run by run.
    """

    n: int
    metrics: dict[str, NDArray[np.float64]]
    diverged: NDArray[np.bool_]
    variations: dict[str, NDArray[np.float64]]
    wall_s: float
    samples: int
    duration_s: float
    traces: dict[str, NDArray[np.float64]] | None = None
    compiled: bool = False

    @property
    def run_seconds_per_s(self) -> float:
        """Simulated run-seconds per wall-clock second."""
        return self.n * self.duration_s / self.wall_s if self.wall_s > 0 else math.inf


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


def _run_sections(plant: Mapping[str, Any], controller: Mapping[str, Any],
                  var: Mapping[str, NDArray[np.float64]], i: int,
                  seed: int | None) -> tuple[dict[str, Any], dict[str, Any]]:
    """The flat sections of run ``i``: the scenario's with the run's values in."""
    p, c = dict(plant), dict(controller)
    for key, values in var.items():
        node, _, name = key.partition('.')
        (p if node == 'plant' else c)[name] = values[i].item()
    if seed is not None:
        p['sensors.seed'] = seed
    return p, c


def simulate_batch(plant_params: Mapping[str, Any], controller_params: Mapping[str, Any],
                   duration_s: float, variations: Mapping[str, ArrayLike] | None = None, *,
                   n: int | None = None, traces: bool = False) -> BatchResult:
    """Run ``N`` closed loops offline for ``duration_s`` of sim time each.

    Args:
        plant_params: Flat plant parameters (``plant`` section of a scenario), shared by all runs.
        controller_params: Flat controller parameters (``controller`` section).
        duration_s: Sim time per run (s); ``round(duration_s * rate_hz)`` samples.
        variations: Per-run values, keyed ``plant.<param>`` or ``controller.<param>`` (module
            docstring), each of shape ``(N,)``.
        n: Number of runs when nothing varies (identical runs apart from the noise seeds);
            otherwise it must equal the variations' length.
        traces: Keep every sample of every run (memory ``~ 10 N K`` floats).

    Returns:
        The per-run figures (and traces).

    Raises:
        ParameterError: for an unknown or fixed variation key, or a run whose parameters a
            single run would reject (the message names the run).
    """
    count, var = _split_variations(variations, n)
    unknown = [k for k in var if not k.startswith(('plant.', 'controller.'))]
    if unknown:
        raise ParameterError(
            f'variation keys must start with plant. or controller., got {", ".join(unknown)}')
    fixed = sorted(set(var) & set(FIXED))
    if fixed:
        raise ParameterError(f'unsupported variation(s): {", ".join(fixed)}: they change what a '
                             'run is; run one batch per value instead')
    cfg, base = build_plant(plant_params)
    samples = int(round(duration_s * cfg.rate_hz))
    dt = base.dt
    runs = []
    for i in range(count):
        seed = None if 'plant.sensors.seed' in var else base.sensors.seed + i
        p_i, c_i = _run_sections(plant_params, controller_params, var, i, seed)
        try:
            _, sim = build_plant(p_i)
        except ParameterError as err:
            raise ParameterError(f'plant run {i}: {err}') from None
        try:
            law, _ = build_control_law(c_i)
        except ParameterError as err:
            raise ParameterError(f'controller run {i}: {err}') from None
        runs.append((sim, law))
    metrics = {k: np.full(count, np.nan) for k in METRIC_KEYS}
    diverged = np.zeros(count, dtype=bool)
    rows: dict[str, list[NDArray[np.float64]]] = {k: [] for k in _TRACE_KEYS}
    start = time.perf_counter()
    # Without traces only a scratch record per thread is kept: all runs go in one parallel
    # call (groups left both threads idle while Python stacked the next group's arrays).
    size = GROUP if traces else count
    for lo in range(0, count, size):
        group = runs[lo:lo + size]
        gone, figures, traced = _run_group(group, samples, traces)
        diverged[lo:lo + len(group)] = gone
        for j, key in enumerate(METRIC_KEYS):
            metrics[key][lo:lo + len(group)] = figures[:, j]
        for trace in traced or ():
            for key in _TRACE_KEYS:
                series = getattr(trace, key)
                full = np.full((samples,) + series.shape[1:], np.nan)
                full[:len(series)] = series
                rows[key].append(full)
    wall = time.perf_counter() - start
    trace_out = None
    if traces:
        trace_out = {'t': np.arange(samples) * dt, **{k: np.stack(v) for k, v in rows.items()}}
    return BatchResult(n=count, metrics=metrics, diverged=diverged, variations=var, wall_s=wall,
                       samples=samples, duration_s=samples * dt, traces=trace_out,
                       compiled=_compiled_group(runs))


def _compiled_group(runs: list[tuple[PlantSimulator, ControlLaw]]) -> bool:
    """Whether the runs go through one compiled batch loop: every law compiled, on the same
    kernels (:mod:`dz_control.kernels.compiled`), with blocks of one size to stack."""
    return all(law.compiled for _, law in runs) and len(
        {(s.c.size, s.buf.shape, law.cc.size, law.cs.size, law.out.size, law.kernels)
         for s, law in runs}) == 1


def _run_group(runs: list[tuple[PlantSimulator, ControlLaw]], samples: int, traces: bool,
               ) -> tuple[NDArray[np.bool_], NDArray[np.float64], list[Trace] | None]:
    """``(diverged, figures, traces)`` of a group of runs: ``(runs,)``, ``(runs,
    len(METRIC_KEYS))`` (NaN for a diverged run), and the traces when asked for.

    Compiled runs (a built-in law, or a plug-in with a kernel) run in parallel, each with the
    law's compiled loop and its figures on the same core (only the error, effort and voltage
    are recorded unless ``traces``); runs with a controller written in Python run through
    :func:`~dz_control.simulate.closed_loop`."""
    n = len(runs)
    figures = np.full((n, len(METRIC_KEYS)), np.nan)
    if not _compiled_group(runs):
        traced = [closed_loop(sim, law, samples) for sim, law in runs]
        for i, (trace, (sim, _)) in enumerate(zip(traced, runs)):
            if not trace.diverged:
                got = summarize(trace.error, trace.effort, trace.voltage, sim.dt)
                figures[i] = [got[k] for k in METRIC_KEYS]
        return np.array([t.diverged for t in traced]), figures, traced if traces else None
    sim0, law0 = runs[0]
    width = record_width(sim0, law0) if traces else len(BASE_COLUMNS)
    # Without traces only the figures are wanted: one scratch record per thread, reused run
    # after run (it stays in cache), instead of 256 runs x 20,000 samples x 3 columns = 123 MB
    # of fresh pages written once and read back once per group.
    rec = np.empty((n if traces else min(n, numba.get_num_threads()), samples, width))
    done = np.zeros(n, dtype=np.int64)
    status = np.zeros(n, dtype=np.int64)
    # The noise only enters the torque reading, which no controller reads: drawn for traces
    # (without, the kernel never reads it: one column, not 256 x 20,000 zeros a group).
    noise_rows = (np.stack([sim.torque_noise(samples) for sim, _ in runs]) if traces
                  else np.zeros((n, 1)))
    law0.kernels.loops(np.stack([s.c for s, _ in runs]), np.stack([s.s for s, _ in runs]),
                       np.stack([s.buf for s, _ in runs]), np.stack([l.cc for _, l in runs]),
                       np.stack([l.cs for _, l in runs]), np.stack([l.out for _, l in runs]),
                       noise_rows, rec, done, status, figures)
    if np.any(status == PLANT_FAILED):
        raise SimulationError('plant kernel: the delay history does not hold x(t - tau)')
    traced = ([trace_from_record(sim, law, rec[i], int(done[i]), int(status[i]))
               for i, (sim, law) in enumerate(runs)] if traces else None)
    return status == DIVERGED, figures, traced
