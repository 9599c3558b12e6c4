"""Reference kernel: the multisine or set-point sample ``(x_d, x_d', x_d'')``.

:class:`~dz_control.reference.MultiSine`: ``x_d(t) = offset + sum_i a_i sin(w_i t + phi_i)``
with analytic derivatives; :class:`~dz_control.reference.SetPoint`: ``x_d = offset``,
derivatives 0.

Reference block (float64, shape ``(R_HEADER + 3 n,)``)::

    [kind, offset, n, a_1 .. a_n, w_1 .. w_n, phi_1 .. phi_n]

``kind`` is :data:`SETPOINT` or :data:`MULTISINE`; ``offset`` and ``a_i`` in the units of the
regulated joint (rad, m or state units), ``w_i`` in rad/s, ``phi_i`` in rad; a set point has
``n = 0``.
"""
from __future__ import annotations

import math

import numpy as np

from dz_plant.kernels.jit import kernel

__all__ = ['MULTISINE', 'REFERENCE_KINDS', 'R_HEADER', 'R_KIND', 'R_N', 'R_OFFSET', 'SETPOINT',
           'reference_sample', 'reference_size']

#: Reference kinds (``reference.kind``).
SETPOINT = 0
MULTISINE = 1
REFERENCE_KINDS = {'setpoint': SETPOINT, 'multisine': MULTISINE}
# -- block header ---------------------------------------------------------------------------
R_KIND, R_OFFSET, R_N = range(3)
R_HEADER = 3


def reference_size(n: int) -> int:
    """Length of a reference block with ``n`` sines."""
    return R_HEADER + 3 * n


@kernel
def reference_sample(r: np.ndarray, t: float) -> tuple[float, float, float]:
    """``(x_d(t), x_d'(t), x_d''(t))`` of the reference block ``r`` at time ``t`` (s).

    The sums run in the order of :meth:`MultiSine.sample <dz_control.reference.MultiSine.sample>`
    (``p += a s``, ``v += a w c``, ``acc -= a w w s``, sine by sine).
    """
    p = r[R_OFFSET]
    if r[R_KIND] != MULTISINE:
        return p, 0.0, 0.0
    n = int(r[R_N])
    v, a = 0.0, 0.0
    for i in range(n):
        amp = r[R_HEADER + i]
        w = r[R_HEADER + n + i]
        phi = r[R_HEADER + 2 * n + i]
        s, c = math.sin(w * t + phi), math.cos(w * t + phi)
        p += amp * s
        v += amp * w * c
        a -= amp * w * w * s
    return p, v, a
