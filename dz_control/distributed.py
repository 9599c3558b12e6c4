"""Monte Carlo sweeps on ``dask.distributed``: the cluster a sweep runs on, and its benchmark.

:func:`dask_client` starts a local cluster (``workers=N``: ``N`` worker processes of one thread
each, bound to 127.0.0.1, no dashboard) or connects to an existing scheduler
(``scheduler='tcp://HOST:8786'``, workers started there with ``dask worker tcp://HOST:8786`` on
hosts with this package installed), yields its ``Client`` and closes everything at the end.
Pass the client to :func:`dz_control.sweep.sweep` (``client=``): each chunk of the sweep becomes
one task (``simulate_batch`` on that chunk's draws and seeds), gathered in chunk order; the
draws are made once, in the caller, so a seed gives the in-process results bit for bit.

Failures are dz_servo errors, never a traceback: an unreachable scheduler, a cluster that does
not start or has no worker is a :class:`~dz_control.errors.RunError` (exit 1); a malformed
address or worker count is a :class:`~dz_plant.errors.ParameterError` (exit 2).

dask is a heavy dependency needed by distributed sweeps alone: it is imported inside the
functions here, so ``import dz_control.distributed`` (and any in-process sweep) loads without it.
"""
from __future__ import annotations

import contextlib
import logging
import re
import statistics
import time
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import numpy as np

from dz_control.batch import simulate_batch
from dz_control.errors import RunError
from dz_control.scenario import load_scenario
from dz_control.sweep import PRESETS, Distribution, SweepResult, sweep
from dz_plant.errors import DzServoError, ParameterError

if TYPE_CHECKING:  # annotations only
    from distributed import Client

__all__ = ['CONNECT_TIMEOUT_S', 'WORKER_TIMEOUT_S', 'bench_dask', 'dask_client',
           'same_results']

#: Seconds to wait for the scheduler to answer (``--scheduler``).
CONNECT_TIMEOUT_S = 10.0
#: Seconds to wait for a first worker on an existing scheduler.
WORKER_TIMEOUT_S = 60.0

_ADDRESS = re.compile(r'^(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[^:/\s\[\]]+):(\d{1,5})$')


def _distributed() -> Any:
    # dask is a heavy optional dependency, needed only by distributed sweeps: imported lazily.
    try:
        import distributed
    except ImportError as err:
        raise RunError('distributed sweeps need dask and distributed '
                       f'(pip install -r requirements.txt): {err}') from None
    return distributed


@contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None, *,
                connect_timeout_s: float = CONNECT_TIMEOUT_S,
                worker_timeout_s: float = WORKER_TIMEOUT_S) -> Iterator[Client]:
    """A ``dask.distributed.Client`` on a new local cluster or an existing scheduler.

    Args:
        workers: Start a ``LocalCluster`` of this many worker processes (one thread each,
            127.0.0.1 only, dashboard off).
        scheduler: Or connect to the scheduler at this address (``tcp://HOST:PORT``).
        connect_timeout_s: Seconds to wait for the scheduler to answer.
        worker_timeout_s: Seconds to wait for a first worker on an existing scheduler.

    Yields:
        The client; on exit it is closed, and the local cluster with it.

    Raises:
        ParameterError: neither or both of ``workers``/``scheduler``, ``workers < 1``, or an
            address that is not ``tcp://HOST:PORT``.
        RunError: the cluster does not start, the scheduler cannot be reached or no worker
            joins it.
    """
    if (workers is None) == (scheduler is None):
        raise ParameterError('give either a worker count or a scheduler address')
    if workers is not None and workers < 1:
        raise ParameterError(f'--workers must be >= 1, got {workers}')
    if scheduler is not None and not _ADDRESS.match(scheduler):
        raise ParameterError(f'--scheduler must be tcp://HOST:PORT, got {scheduler!r}')
    if not connect_timeout_s > 0:
        raise ParameterError(f'connect timeout must be > 0 s, got {connect_timeout_s}')
    dd = _distributed()
    cluster = None
    client = None
    try:
        if workers is not None:
            try:
                # Workers' own logs are silenced: every failure of a task reaches the caller
                # through its future and is reported once, as a dz_servo error. With the
                # dashboard off the scheduler still serves its health routes on 127.0.0.1
                # (8787, or a free port when another cluster holds it: not worth a warning).
                with warnings.catch_warnings():
                    warnings.filterwarnings('ignore', message='Port .* is already in use',
                                            category=UserWarning)
                    cluster = dd.LocalCluster(n_workers=workers, threads_per_worker=1,
                                              processes=True, host='127.0.0.1',
                                              dashboard_address=None,
                                              silence_logs=logging.CRITICAL)
                client = dd.Client(cluster, set_as_default=False)
            except Exception as err:  # noqa: BLE001 - ports, spawn, memory: a run failure
                raise RunError(f'cannot start a local dask cluster of {workers} workers: '
                               f'{type(err).__name__}: {err}') from None
        else:
            try:
                client = dd.Client(scheduler, timeout=connect_timeout_s, set_as_default=False)
            except Exception as err:  # noqa: BLE001 - OSError / TimeoutError of the comm
                raise RunError(f'cannot connect to the dask scheduler at {scheduler} '
                               f'(is `dask scheduler` running there?): {err}') from None
            try:
                client.wait_for_workers(1, timeout=worker_timeout_s)
            except Exception:  # noqa: BLE001 - TimeoutError, or the scheduler went away
                raise RunError(f'no dask worker joined {scheduler} within {worker_timeout_s:g} '
                               f's (start one with `dask worker {scheduler}`)') from None
        yield client
    finally:
        for closable in (client, cluster):
            if closable is not None:
                # Closing must not hide the run's own error.
                with contextlib.suppress(Exception):
                    closable.close()


def same_results(a: SweepResult, b: SweepResult) -> bool:
    """True when two sweeps have bitwise equal draws, per-run figures, diverged flags and
    stats (NaN equal to NaN)."""
    def eq(x: np.ndarray, y: np.ndarray) -> bool:
        return x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes()
    return (a.draws.keys() == b.draws.keys() and a.metrics.keys() == b.metrics.keys()
            and all(eq(a.draws[k], b.draws[k]) for k in a.draws)
            and all(eq(a.metrics[k], b.metrics[k]) for k in a.metrics)
            and eq(a.diverged, b.diverged) and _stats_equal(a.stats, b.stats))


def _stats_equal(a: dict[str, dict[str, float]], b: dict[str, dict[str, float]]) -> bool:
    if a.keys() != b.keys():
        return False
    for key, cols in a.items():
        if cols.keys() != b[key].keys():
            return False
        for col, x in cols.items():
            if np.float64(x).tobytes() != np.float64(b[key][col]).tobytes():
                return False
    return True


def _warm_up(scenario: str) -> int:
    """Run on every worker before timing: loads the package and its compiled kernels."""
    sections = load_scenario(scenario)
    simulate_batch(sections['plant'], sections['controller'], 0.01, n=1)
    return 0


def _spread(values: Sequence[float]) -> dict[str, Any]:
    return {'median': float(statistics.median(values)), 'min': float(min(values)),
            'max': float(max(values)), 'repeats': len(values),
            'values': [float(v) for v in values]}


def bench_dask(n: int = 200, workers: int = 2, duration_s: float = 1.0, repeats: int = 3, *,
               scenario: str = 'pmsm', chunk: int | None = None) -> dict[str, Any]:
    """Run-seconds per wall second of a sweep on a local dask cluster and in process.

    The sweep is ``n`` runs of ``scenario`` for ``duration_s`` each with the dead-zone
    estimates +-20 % (``--deadzone-error 0.2``), in ``chunk``-run tasks (default: four tasks per
    worker). One local cluster of ``workers`` processes is started and warmed up (package and
    kernels loaded on every worker) before timing; each repeat times the whole
    :func:`~dz_control.sweep.sweep` call (submission, runs, gathering, summary) in process and
    on the cluster, with seed ``r``. Figure: ``n * duration_s / wall``.

    Returns:
        ``{'dask': {'run_seconds_per_s': {median, min, max, repeats, values},
        'in_process_run_seconds_per_s': {...}, 'workers', 'n', 'duration_s', 'chunk',
        'speedup' (median ratio), 'bitwise_equal'}}``.

    Raises:
        ParameterError: ``n``, ``workers``, ``repeats`` < 1 or ``duration_s`` <= 0.
        RunError: the cluster does not start or a worker fails.
    """
    if n < 1 or workers < 1 or repeats < 1:
        raise ParameterError(f'bench_dask needs n, workers, repeats >= 1, got {n}, {workers}, '
                             f'{repeats}')
    if not duration_s > 0:
        raise ParameterError(f'bench_dask duration must be > 0, got {duration_s}')
    if chunk is None:
        chunk = max(1, -(-n // (4 * workers)))
    sections = load_scenario(scenario)
    dists = {k: Distribution('rel', -0.2, 0.2) for k in PRESETS['deadzone_error']}
    local, remote = [], []
    equal = True
    _warm_up(scenario)
    with dask_client(workers=workers) as client:
        try:
            client.run(_warm_up, scenario)
        except DzServoError:
            raise
        except Exception as err:  # noqa: BLE001 - a worker failed to load the package
            raise RunError(f'dask workers cannot run a sweep: {type(err).__name__}: {err}') \
                from None
        for r in range(repeats):
            start = time.perf_counter()
            a = sweep(sections, dists, n, r, duration_s=duration_s, chunk=chunk)
            local.append(n * duration_s / (time.perf_counter() - start))
            start = time.perf_counter()
            b = sweep(sections, dists, n, r, duration_s=duration_s, chunk=chunk, client=client)
            remote.append(n * duration_s / (time.perf_counter() - start))
            equal = equal and same_results(a, b)
    out_remote, out_local = _spread(remote), _spread(local)
    return {'dask': {'run_seconds_per_s': out_remote, 'in_process_run_seconds_per_s': out_local,
                     'workers': workers, 'n': n, 'duration_s': duration_s, 'chunk': chunk,
                     'speedup': out_remote['median'] / out_local['median'],
                     'bitwise_equal': equal}}
