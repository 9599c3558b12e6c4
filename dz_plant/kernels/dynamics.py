"""The model dispatch: one kernel ``x' = dynamics(model, t, x, u, x(t - tau))`` for every model.

Models are selected by an integer id, not by passing a compiled function: from Python a
function argument costs about 14 us per call (numba types the dispatcher each time; measured),
against 0.2 us per array argument, and the nodes call the plant 2,000 times a second.

A model written in plain Python (a plug-in, or a test's model) gets a negative id from
:func:`python_model_id`; the kernel then calls its ``dynamics`` method back through numba's
object mode, so every compiled loop also runs Python models, at Python's speed.
"""
from __future__ import annotations

from typing import Any

import numba
import numpy as np

from dz_plant.kernels.delay import delay_example_1_derivative, delay_example_2_derivative
from dz_plant.kernels.jit import inline_kernel, kernel
from dz_plant.kernels.pendulum import CART, FURUTA, pendulum_derivative
from dz_plant.kernels.pmsm import pmsm_derivative

__all__ = ['FAST_STATES', 'MODEL_IDS', 'derivative', 'dynamics', 'dynamics_rows', 'python_model_id']

#: Model name -> kernel id.
MODEL_IDS = {'pmsm': 0, 'cart_pendulum': 1, 'furuta': 2, 'delay_example_1': 3,
             'delay_example_2': 4}


#: Most states a built-in model has: :func:`derivative` carries this many scalars.
FAST_STATES = 4

_PYTHON_MODELS: list[Any] = []


def python_model_id(model: Any) -> int:
    """The (negative) kernel id under which the kernels call ``model.dynamics`` back."""
    for i, known in enumerate(_PYTHON_MODELS):
        if known is model:
            return -1 - i
    _PYTHON_MODELS.append(model)
    return -len(_PYTHON_MODELS)


def _python_dynamics(model: int, t: float, x: np.ndarray, u: float, xd: np.ndarray,
                     out: np.ndarray) -> None:
    delayed = xd.copy() if _PYTHON_MODELS[-1 - model].delay_s > 0.0 else None
    out[:] = _PYTHON_MODELS[-1 - model].dynamics(t, x.copy(), u, delayed)


@kernel
def _call_python_model(model: int, t: float, x: np.ndarray, u: float, xd: np.ndarray,
                       out: np.ndarray) -> None:
    # Its own function: a caller holding an object-mode block ran 2x slower (measured: the
    # PMSM kernel 64 ns, the dispatch around it 131 ns with the block inline).
    with numba.objmode():
        _python_dynamics(model, t, x, u, xd, out)


@inline_kernel
def derivative(model: int, t: float, x0: float, x1: float, x2: float, x3: float, u: float,
               xd: np.ndarray, p: np.ndarray) -> tuple[float, float, float, float]:
    """``x'`` of the built-in model ``model`` (:data:`MODEL_IDS`, ``>= 0``) at time ``t`` (s),
    the state held as four scalars (``x0..x3``, SI units; a shorter state is padded with 0.0
    and gets 0.0 slopes there): the plant step keeps the state in locals through the RK4
    stages with this form (see :mod:`dz_plant.kernels.plant`).

    Args:
        u: Actuator effort after the dead-zone (N m, N or 1).
        xd: ``x(t - tau)`` for the delay models (ignored by the others), shape ``(n_states,)``.
        p: The model's parameter block.
    """
    if model == 0:
        d0, d1 = pmsm_derivative(t, x0, x1, u, p)
        return d0, d1, 0.0, 0.0
    if model == 1:
        return pendulum_derivative(CART, x1, x2, x3, u, p)
    if model == 2:
        return pendulum_derivative(FURUTA, x1, x2, x3, u, p)
    if model == 3:
        d0, d1, d2 = delay_example_1_derivative(t, x0, x1, x2, u, xd, p)
        return d0, d1, d2, 0.0
    return delay_example_2_derivative(t, x0, x1, x2, x3, u, xd, p)


@inline_kernel
def dynamics(model: int, t: float, x: np.ndarray, u: float, xd: np.ndarray, p: np.ndarray,
             out: np.ndarray) -> None:
    """``out = x'`` of model ``model`` (:data:`MODEL_IDS`, or a Python model's negative id) at
    time ``t`` (s): the array form of :func:`derivative`.

    Args:
        model: Kernel id.
        t: Time (s).
        x: State, shape ``(n_states,)``, SI units.
        u: Actuator effort after the dead-zone (N m, N or 1).
        xd: ``x(t - tau)`` for the delay models (ignored by the others), shape of ``x``.
        p: The model's parameter block.
        out: Receives ``x'``, shape of ``x``.
    """
    if model < 0:
        _call_python_model(model, t, x, u, xd, out)
        return
    n = x.shape[0]
    d = derivative(model, t, x[0], x[1] if n > 1 else 0.0, x[2] if n > 2 else 0.0,
                   x[3] if n > 3 else 0.0, u, xd, p)
    for i in range(n):
        out[i] = d[i]


@kernel
def dynamics_rows(model: int, t: float, x: np.ndarray, u: np.ndarray, xd: np.ndarray,
                  p: np.ndarray, out: np.ndarray) -> None:
    """:func:`dynamics` for each row of ``x`` (shape ``(N, n_states)``), ``u`` of shape ``(N,)``,
    ``xd`` like ``x``; the batch form of the model interface."""
    for i in range(x.shape[0]):
        dynamics(model, t, x[i], u[i], xd[i], p, out[i])
