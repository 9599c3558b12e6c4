"""A control law's compiled entry points: the built-in laws', and a plug-in's compiled in.

:class:`CompiledLaw` holds the three kernels a law runs through: ``step`` (one sample,
:func:`~dz_control.kernels.control.control_step`, the nodes), ``loop`` (a run,
:func:`~dz_control.kernels.loop.closed_loop`, the offline loop) and ``loops`` (runs in
parallel, :func:`~dz_control.kernels.loop.closed_loops`, the batch engine).

* :data:`BUILTIN`: the module-level kernels themselves, cached on disk, dispatching on the
  built-in ids (:data:`~dz_control.kernels.control.law_effort` is
  :func:`~dz_control.kernels.control.builtin_effort`).
* :func:`compile_law`: the same kernels with a plug-in's law bound in (one copy of each kernel's
  bytecode, :func:`dz_plant.kernels.jit.rebound`): the reference, the inverse, the layout
  check, the loop and its figures are the built-ins' code, and the plug-in's kernel is
  compiled into it, inlined, instead of being called through a function argument (~14 us a
  call from Python, ``dz_plant/kernels/dynamics.py``). Compiled once per process and kernel
  (numba cannot cache these copies on disk, see :func:`~dz_plant.kernels.jit.rebound`), each
  entry point when first called.

A plug-in's kernel (:class:`dz_control.controllers.base.CompiledController`)::

    kernel(g, cs, t, position, velocity, x_d, xd_dot, xd_ddot, dt, sig) -> u

``g`` its gains block (float64, the controller's ``gains_block``), ``cs`` its state block
(float64, at least ``CS_SIZE`` long, advanced in place), ``t`` (s), the measured
``position``/``velocity`` (float64, ``(n_joints,)``), the reference sample of the regulated
joint ``x_d``, ``x_d'``, ``x_d''``, the period ``dt`` (s), ``sig`` (float64, its signals, in
``signal_names`` order), and it returns the effort ``u`` (N m or N) before the inverse. A state
entry that is not finite sets :data:`~dz_control.kernels.control.STATUS_STATE`.
"""
from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

import numpy as np

from dz_control.kernels import control as _control
from dz_control.kernels import loop as _loop
from dz_control.kernels.control import PLUGIN, STATUS_OK, STATUS_STATE
from dz_plant.kernels.jit import kernel as _kernel
from dz_plant.kernels.jit import rebound
from dz_plant.kernels.plant import plant_step

__all__ = ['BUILTIN', 'CompiledLaw', 'compile_law']


class CompiledLaw(NamedTuple):
    """The kernels of a law (module docstring): ``step``, ``loop``, ``loops``."""

    step: Any
    loop: Any
    loops: Any


#: The built-in laws' kernels, cached on disk.
BUILTIN = CompiledLaw(_control.control_step, _loop.closed_loop, _loop.closed_loops)

#: :func:`~dz_plant.kernels.plant.plant_step` called, not inlined, in a plug-in's loop: its
#: code is then the cached one the simulator calls, and the plug-in's loop compiles the
#: control side only. Measured (PMSM, pd_precomp, first 0.01 s run of a process, plant
#: kernels cached): with the plant inlined 27.0 s, called 1.7-2.0 s; a 10 s run's realtime
#: factor 961 [852, 964] inlined against 941 [828, 951] called (median [min, max] of 5, load
#: 1.0-1.7): within the spread.
_PLANT_STEP = _kernel(plant_step.py_func)

#: The plug-in's kernel :func:`plugin_effort` calls: bound per plug-in by :func:`compile_law`.
plugin_kernel: Any = None


def plugin_effort(cc: np.ndarray, g: np.ndarray, cs: np.ndarray, t: float,
                  position: np.ndarray, velocity: np.ndarray, x_d: float, xd_dot: float,
                  xd_ddot: float, dt: float, sig: np.ndarray) -> tuple[float, int]:
    """:data:`~dz_control.kernels.control.law_effort` of a plug-in: its kernel's ``u``, and
    :data:`STATUS_STATE` when a state entry is not finite (a template: compiled only as the
    copies :func:`compile_law` makes)."""
    u = plugin_kernel(g, cs, t, position, velocity, x_d, xd_dot, xd_ddot, dt, sig)
    status = STATUS_OK
    for i in range(cs.shape[0]):
        if not math.isfinite(cs[i]):
            status = STATUS_STATE
    return u, status


@functools.lru_cache(maxsize=None)
def compile_law(kernel: Any) -> CompiledLaw:
    """The kernels of the law whose effort is the plug-in ``kernel`` (module docstring).

    Args:
        kernel: A numba ``njit`` function of the signature above; its options are kept, and
            ``inline='always'`` added, so that it is inlined into the sample as the built-in
            laws are.

    Returns:
        The law's :class:`CompiledLaw`, the same object for the same kernel (compiled when
        each entry point is first called: measured in ``docs/PLUGINS.md``).
    """
    options = {k: v for k, v in getattr(kernel, 'targetoptions', {}).items()
               if k in ('nogil', 'error_model')}
    inlined = rebound(kernel, {**options, 'inline': 'always'})
    effort = rebound(plugin_effort, {'nogil': True, 'error_model': 'numpy', 'inline': 'always'},
                     plugin_kernel=inlined)
    layout_ok = rebound(_control.layout_ok, LAW_IDS=(PLUGIN, PLUGIN))
    sample = rebound(_control.control_sample, law_effort=effort)
    step = rebound(_control.control_step, layout_ok=layout_ok, control_sample=sample)
    loop = rebound(_loop.closed_loop, layout_ok=layout_ok, control_sample=sample,
                   plant_step=_PLANT_STEP)
    return CompiledLaw(step, loop, rebound(_loop.closed_loops, closed_loop=loop))
