"""Pendulum kernels (paper 000): the cart pendulum and the Furuta pendulum in robot form.

``M(q) q'' + C(q, q') q' + G(q) + B q' = [u, 0]`` with ``q = [q1, q2]``, ``q2`` the pendulum
angle ``th`` (0 upright), the actuated joint ``q1`` (cart position in m, or arm angle in rad).
``C q'`` uses the Christoffel identity ``C q' = M' q' - [q'^T (dM/dq_k) q' / 2]_k``, and
``G = [0, -m g l sin th]`` (``V = m g l cos th``). Only ``th`` enters ``M``, so ``dM/dq_1`` is
the one non-zero gradient (``dM/dq_0 = 0``).

Parameter blocks (the fields of the parameter dataclasses, in order):

* cart: ``I, M_c, m, l, g, b_cart, b_pendulum``;
* Furuta: ``I0, J1, m1, m2 (unused), L0, l1, g, b_arm, b_pendulum``.
"""
from __future__ import annotations

import math

import numpy as np

from dz_plant.kernels.jit import inline_kernel, kernel

__all__ = ['CART_PARAMS', 'FURUTA_PARAMS', 'CART', 'FURUTA', 'pendulum_coriolis',
           'pendulum_coriolis_bar', 'pendulum_damping', 'pendulum_derivative', 'pendulum_gravity',
           'pendulum_mass_gradient', 'pendulum_mass_matrix', 'pendulum_n_vector',
           'pendulum_terms']

CART_PARAMS = ('pendulum_inertia', 'cart_mass', 'pendulum_mass', 'pendulum_length', 'gravity',
               'cart_damping', 'pendulum_damping')
FURUTA_PARAMS = ('arm_inertia', 'pendulum_inertia', 'pendulum_mass', 'arm_mass', 'arm_length',
                 'pendulum_length', 'gravity', 'arm_damping', 'pendulum_damping')
#: Which pendulum a kernel evaluates.
CART = 1
FURUTA = 2


@inline_kernel
def pendulum_mass_matrix(kind: int, th: float, p: np.ndarray) -> tuple[float, float, float]:
    """``(M11, M12, M22)`` of the symmetric inertia matrix at pendulum angle ``th`` (rad)."""
    if kind == CART:
        m, l = p[2], p[3]
        return p[1] + m, -m * l * math.cos(th), p[0] + m * l ** 2
    m1, l0, l1 = p[2], p[4], p[5]
    s = math.sin(th)
    return (p[0] + m1 * (l0 ** 2 + l1 ** 2 * s ** 2), -m1 * l1 * l0 * math.cos(th),
            p[1] + m1 * l1 ** 2)


@inline_kernel
def pendulum_mass_gradient(kind: int, th: float, p: np.ndarray) -> tuple[float, float]:
    """``(dM11/dth, dM12/dth)``; ``dM22/dth = 0`` and nothing depends on ``q1``."""
    if kind == CART:
        return 0.0, p[2] * p[3] * math.sin(th)
    m1, l0, l1 = p[2], p[4], p[5]
    return m1 * l1 ** 2 * math.sin(2.0 * th), m1 * l1 * l0 * math.sin(th)


@inline_kernel
def pendulum_gravity(kind: int, th: float, p: np.ndarray) -> float:
    """``G_2 = -m g l sin th`` (N m); ``G_1 = 0``."""
    if kind == CART:
        return -p[2] * p[4] * p[3] * math.sin(th)
    return -p[2] * p[6] * p[5] * math.sin(th)


@inline_kernel
def pendulum_damping(kind: int, p: np.ndarray) -> tuple[float, float]:
    """Viscous friction ``(b_1, b_2)`` of the two joints."""
    if kind == CART:
        return p[5], p[6]
    return p[7], p[8]


@inline_kernel
def pendulum_terms(kind: int, th: float, qd0: float, qd1: float,
                   p: np.ndarray) -> tuple[float, float, float, float]:
    """``(C q')_1, (C q')_2`` (the Christoffel ``C``) and ``(M' q')_1, (M' q')_2``.

    With ``d11 = dM11/dth``, ``d12 = dM12/dth`` (the only gradients): ``M' q' = qd1 [d11 qd0 +
    d12 qd1, d12 qd0]`` and ``q'^T (dM/dth) q' = d11 qd0^2 + 2 d12 qd0 qd1``.
    """
    d11, d12 = pendulum_mass_gradient(kind, th, p)
    m_dot_qd_0 = d11 * qd1 * qd0 + d12 * qd1 * qd1
    m_dot_qd_1 = d12 * qd1 * qd0
    quad = d11 * qd0 * qd0 + d12 * qd0 * qd1 + d12 * qd1 * qd0
    return m_dot_qd_0 - 0.5 * 0.0, m_dot_qd_1 - 0.5 * quad, m_dot_qd_0, m_dot_qd_1


@kernel
def pendulum_coriolis(kind: int, th: float, qd0: float, qd1: float,
                      p: np.ndarray) -> tuple[float, float, float, float]:
    """The Christoffel matrix ``C_kj = (M'_kj + sum_i dM_ki/dq_j qd_i - sum_i dM_ij/dq_k qd_i)/2``
    as ``(C00, C01, C10, C11)``; ``M' - 2 C`` is skew-symmetric."""
    d11, d12 = pendulum_mass_gradient(kind, th, p)
    md00, md01, md10, md11 = d11 * qd1, d12 * qd1, d12 * qd1, 0.0 * qd1   # M'
    cr01, cr11 = d11 * qd0 + d12 * qd1, d12 * qd0 + 0.0 * qd1              # cross terms
    gr10, gr11 = d11 * qd0 + d12 * qd1, d12 * qd0 + 0.0 * qd1              # gradient terms
    return (0.5 * (md00 + 0.0 - 0.0), 0.5 * (md01 + cr01 - 0.0), 0.5 * (md10 + 0.0 - gr10),
            0.5 * (md11 + cr11 - gr11))


@kernel
def pendulum_coriolis_bar(kind: int, th: float, qd0: float, qd1: float,
                          p: np.ndarray) -> tuple[float, float, float, float]:
    """Lemma 2's ``C_bar = M'/2`` (the paper's choice in eqs. 29, 31) as 4 entries."""
    d11, d12 = pendulum_mass_gradient(kind, th, p)
    return 0.5 * (d11 * qd1), 0.5 * (d12 * qd1), 0.5 * (d12 * qd1), 0.5 * (0.0 * qd1)


@kernel
def pendulum_n_vector(kind: int, th: float, qd0: float, qd1: float,
                      p: np.ndarray) -> tuple[float, float]:
    """Lemma 2's ``N = G + (C - C_bar) q' + B q'`` (paper 000), both entries (the matrix form,
    not the ``C q'`` identity of :func:`pendulum_terms`: the PDDZ law is defined with it)."""
    c00, c01, c10, c11 = pendulum_coriolis(kind, th, qd0, qd1, p)
    b00, b01, b10, b11 = pendulum_coriolis_bar(kind, th, qd0, qd1, p)
    ct00, ct01, ct10, ct11 = c00 - b00, c01 - b01, c10 - b10, c11 - b11
    d0, d1 = pendulum_damping(kind, p)
    n0 = 0.0 + (ct00 * qd0 + ct01 * qd1) + d0 * qd0
    n1 = pendulum_gravity(kind, th, p) + (ct10 * qd0 + ct11 * qd1) + d1 * qd1
    return n0, n1


@inline_kernel
def pendulum_derivative(kind: int, th: float, qd0: float, qd1: float, u: float,
                        p: np.ndarray) -> tuple[float, float, float, float]:
    """``x' = [q', M^-1 ([u, 0] - C q' - G - B q')]`` for ``x = [q1, th, q1', th']`` (only
    ``th`` and the velocities enter); ``u`` on the actuated joint 0 (N or N m)."""
    c0, c1, _, _ = pendulum_terms(kind, th, qd0, qd1, p)
    b0, b1 = pendulum_damping(kind, p)
    rhs0 = -c0 - 0.0 - b0 * qd0 + u
    rhs1 = -c1 - pendulum_gravity(kind, th, p) - b1 * qd1
    m11, m12, m22 = pendulum_mass_matrix(kind, th, p)
    det = m11 * m22 - m12 * m12
    return qd0, qd1, (m22 * rhs0 - m12 * rhs1) / det, (m11 * rhs1 - m12 * rhs0) / det
