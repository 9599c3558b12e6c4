"""The one way kernels are compiled: numba ``njit`` with an on-disk cache keyed to the source.

Every equation of the package (models, dead-zone, sensors, integrator, inverses, controllers,
the closed loop) is a scalar ``@kernel`` function: compiled once, called from the nodes per
sample, looped over samples by the offline loop and over runs by the batch engine.

Why these options:

* ``cache=True``: a cold compile of a node's entry points takes seconds (measured on this
  2-core machine: about 2 s); from the cache a process is ready in well under a second.
* The cache directory is keyed to the package version *and* a hash of every kernel source file.
  numba checks only the timestamp of a function's own file, so a cached loop would otherwise
  keep inlining the old code of a kernel changed in another file.
* ``error_model='numpy'``: a division by zero gives inf/nan as NumPy does, instead of raising
  from inside a compiled loop (the callers check results and report named errors).
* ``fastmath`` stays off: results must not depend on reassociation (the kernels reproduce the
  NumPy implementation they replaced, operation for operation).

Set ``DZ_SERVO_NUMBA_CACHE`` to choose the cache's parent directory (default
``~/.cache/dz_servo/numba``); ``NUMBA_CACHE_DIR``, when set, wins as numba documents.
"""
from __future__ import annotations

import hashlib
import os
import types
import warnings
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any, TypeVar

__all__ = ['CACHE_DIR', 'inline_kernel', 'kernel', 'lazy_ufunc', 'parallel_kernel', 'rebound']

_PACKAGE_ROOT = Path(__file__).resolve().parents[2]
F = TypeVar('F', bound=Callable[..., Any])


def _version() -> str:
    try:
        return metadata.version('dz_servo')
    except metadata.PackageNotFoundError:
        return 'source'


def _sources_digest() -> str:
    h = hashlib.sha256()
    for pkg in ('dz_plant', 'dz_control'):
        for path in sorted((_PACKAGE_ROOT / pkg).rglob('kernels/*.py')):
            h.update(path.name.encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _cache_dir() -> str:
    if os.environ.get('NUMBA_CACHE_DIR'):
        return os.environ['NUMBA_CACHE_DIR']
    parent = os.environ.get('DZ_SERVO_NUMBA_CACHE',
                            str(Path.home() / '.cache' / 'dz_servo' / 'numba'))
    return str(Path(parent) / f'{_version()}-{_sources_digest()}')


#: Where the compiled kernels are cached.
CACHE_DIR = _cache_dir()
os.environ['NUMBA_CACHE_DIR'] = CACHE_DIR

import numba  # noqa: E402 - NUMBA_CACHE_DIR must be set before numba reads its configuration

numba.config.CACHE_DIR = CACHE_DIR
# A plant model written in Python runs through object mode inside the kernels (by design, see
# dz_plant.kernels.dynamics); numba warns that such code keeps the GIL, which is expected there.
warnings.filterwarnings('ignore', message="Code running in object mode won't allow parallel",
                        category=numba.NumbaWarning)


def kernel(fn: F) -> F:
    """Compile ``fn`` as a cached, GIL-free numba kernel (see the module docstring)."""
    return numba.njit(cache=True, nogil=True, error_model='numpy')(fn)


def inline_kernel(fn: F) -> F:
    """:func:`kernel` inlined into its callers at numba's level (``inline='always'``), for the
    kernels of the sample loop: the array views passed to a called kernel cost reference
    counting and a call each. Measured on this machine (PMSM + AFRC + smooth inverse): the
    plant step in a compiled loop 1,110 ns per sample with the model, dead-zone, sensor and
    RK4 kernels called, 725 ns with them inlined; the whole closed loop 1.5 us per sample with
    the plant and control steps called, 1.1 us with them inlined. The price is compile time
    (a fresh install compiles the loop in tens of seconds, once; ``startup.cold_compile_s``)."""
    return numba.njit(cache=True, nogil=True, error_model='numpy', inline='always')(fn)


def parallel_kernel(fn: F) -> F:
    """:func:`kernel` whose ``numba.prange`` loops run on the machine's cores (the batch
    engine's loop over runs)."""
    return numba.njit(cache=True, nogil=True, error_model='numpy', parallel=True)(fn)


def rebound(fn: Any, options: dict[str, Any] | None = None, **names: Any) -> Any:
    """A copy of the kernel ``fn`` whose global ``names`` are bound to other objects (kernels
    for the functions it calls), compiled with ``fn``'s options (or ``options``), *not* cached.

    How one kernel's code serves several laws: the copy runs ``fn``'s very bytecode, only the
    names it looks up differ (:func:`dz_control.kernels.compiled.compile_law`). Not a closure,
    and not on disk, because numba 0.68 cannot cache either correctly: a closure's cache key
    hashes its cells, and a captured dispatcher pickles with a per-process uuid (numba issues
    #2065, #6264, open), so every process compiled it again (measured here: a new ``.nbc``
    file per run, 3 of 3); a copy differing only in its globals has the same key as ``fn``
    (the key is the bytecode and the cells), so its cached code would be ``fn``'s. ``fn``
    itself stays cached as it was.

    Args:
        fn: A numba dispatcher (its ``py_func`` is copied) or a plain function.
        options: numba ``njit`` options; default ``fn``'s (``nogil``, ``error_model``,
            ``inline``, ``parallel``).
        names: Global name -> the object the copy sees under it.
    """
    py = getattr(fn, 'py_func', fn)
    copy = types.FunctionType(py.__code__, {**py.__globals__, **names}, py.__name__,
                              py.__defaults__, py.__closure__)
    copy.__qualname__, copy.__doc__ = py.__qualname__, py.__doc__
    if options is None:
        options = {k: v for k, v in getattr(fn, 'targetoptions', {}).items()
                   if k in ('nogil', 'error_model', 'inline', 'parallel')}
    return numba.njit(cache=False, **options)(copy)


def lazy_ufunc(signatures: list[str]) -> Callable[[F], Callable[..., Any]]:
    """A NumPy ufunc of a scalar kernel, built (compiled or loaded from the cache) on first use.

    ``numba.vectorize`` with signatures compiles when the module is imported; the broadcast
    forms serve tests and analysis, not the nodes, so a node process would pay for them at
    start-up (measured: about 0.15 s each of the node's 1.1 s warm start).
    """
    def wrap(fn: F) -> Callable[..., Any]:
        built: list[Any] = []

        def ufunc(*args: Any) -> Any:
            if not built:
                built.append(numba.vectorize(signatures, cache=True)(fn))
            return built[0](*args)
        ufunc.__doc__ = fn.__doc__
        ufunc.__name__ = fn.__name__
        return ufunc
    return wrap