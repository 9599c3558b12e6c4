"""One sample of the pendulum PD regulators (paper 000; :mod:`dz_control.controllers.pd`)::

    u = -K_p e12 - K_d e22 + m_1(q, q') - K sign(e22),   e12 = q_r - x_d,  e22 = q_r' - x_d'

with ``r`` the regulated (unactuated) joint ``1 - actuated``, and the model term ``m_1`` the
actuated entry of ``G(q)`` (PD with gravity compensation, ``K = 0``; 0 for both pendulums,
the call is kept so the law stays the printed one) or of Lemma 2's ``N(q, q')`` (PDDZ). Both
come from :mod:`dz_plant.kernels.pendulum`.

Gains block (float64, shape ``(P_HEADER + n_params,)``), at the offsets ``P_*``::

    P_KP         K_p (N/rad or N m/rad)
    P_KD         K_d (N s/rad or N m s/rad)
    P_KSIGN      K of -K sign(e22) (N or N m); 0 for pd_gravity
    P_TERM       TERM_GRAVITY (pd_gravity) or TERM_N_VECTOR (pddz)
    P_KIND       pendulum kind: CART or FURUTA (dz_plant.kernels.pendulum)
    P_ACTUATED   actuated joint (0); the regulated joint is 1 - actuated
    P_NPARAMS    length of the model parameter block
    P_HEADER..   the nominal model's parameters in CART_PARAMS / FURUTA_PARAMS order

Signals (:data:`SIGNALS`, written to ``sig[0:7]``): ``e12`` (rad), ``e22`` (rad/s), ``u``,
``p_term``, ``d_term``, ``model_term``, ``sign_term`` (N or N m).
"""
from __future__ import annotations

import numpy as np

from dz_control.kernels.npops import np_sign
from dz_plant.kernels.jit import kernel
from dz_plant.kernels.pendulum import pendulum_gravity, pendulum_n_vector

__all__ = ['N_SIGNALS', 'P_HEADER', 'SIGNALS', 'TERM_GRAVITY', 'TERM_N_VECTOR', 'pd_law',
           'pd_model_term', 'pd_step']

# -- gains block ----------------------------------------------------------------------------
P_KP, P_KD, P_KSIGN, P_TERM, P_KIND, P_ACTUATED, P_NPARAMS = range(7)
P_HEADER = 7
#: Model terms: the actuated entry of G(q) (pd_gravity) or of N(q, q') (pddz).
TERM_GRAVITY = 0
TERM_N_VECTOR = 1
#: Signal names, in the order of ``_PendulumPD.signals()``.
SIGNALS = ('e12', 'e22', 'u', 'p_term', 'd_term', 'model_term', 'sign_term')
N_SIGNALS = 7


@kernel
def pd_law(error: float, error_rate: float, k_p: float, k_d: float, model_term: float,
           k_sign: float) -> tuple[float, float, float, float]:
    """``(u, p_term, d_term, sign_term)`` of ``u = -k_p e - k_d e' + model_term - k_sign
    sign(e')`` (``np.sign`` semantics: 0 for both zeros, NaN for NaN)."""
    p_term = -k_p * error
    d_term = -k_d * error_rate
    sign_term = -k_sign * np_sign(error_rate)
    return p_term + d_term + model_term + sign_term, p_term, d_term, sign_term


@kernel
def pd_model_term(g: np.ndarray, position: np.ndarray, velocity: np.ndarray) -> float:
    """``g_1`` or ``n_1``: the actuated entry of ``G(q)`` or ``N(q, q')`` (N or N m)."""
    kind = int(g[P_KIND])
    actuated = int(g[P_ACTUATED])
    p = g[P_HEADER:P_HEADER + int(g[P_NPARAMS])]
    th = position[1]
    if g[P_TERM] == TERM_N_VECTOR:
        n0, n1 = pendulum_n_vector(kind, th, velocity[0], velocity[1], p)
        return n0 if actuated == 0 else n1
    g2 = pendulum_gravity(kind, th, p)                     # G = [0, g2]
    return 0.0 if actuated == 0 else g2


@kernel
def pd_step(g: np.ndarray, position: np.ndarray, velocity: np.ndarray, x_d: float,
            xd_dot: float, sig: np.ndarray) -> float:
    """Desired effort on the actuated joint (N or N m) for one sample; signals into ``sig``.

    Args:
        g: Gains block (module docstring).
        position, velocity: Measured joint positions and velocities, shape ``(2,)``.
        x_d, xd_dot: Reference of the pendulum angle (rad) and its rate (rad/s).
        sig: Receives the 7 signals (:data:`SIGNALS`).
    """
    regulated = 1 - int(g[P_ACTUATED])
    error = position[regulated] - x_d
    error_rate = velocity[regulated] - xd_dot
    model_term = pd_model_term(g, position, velocity)
    u, p_term, d_term, sign_term = pd_law(error, error_rate, g[P_KP], g[P_KD], model_term,
                                          g[P_KSIGN])
    sig[0] = error
    sig[1] = error_rate
    sig[2] = u
    sig[3] = p_term
    sig[4] = d_term
    sig[5] = model_term
    sig[6] = sign_term
    return u
