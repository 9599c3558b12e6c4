"""One sample of ARC/AFRC (paper 002, :class:`~dz_control.controllers.adaptive.AdaptiveRobust`).

With ``e = x1 - x_d`` (the equations and discrete-time choices are documented in
:mod:`dz_control.controllers.adaptive`)::

    z = e' + k_z e,  x2eq = x_d' - k_z e,  x2eq' = x_d'' - k_z e',  phi = [-x2eq', -x2, 1]
    u_a = -k_a z - theta_hat . phi              u_f = -lambda_hat psi_f z   (AFRC only)
    u_r = -min(h_r^2/(4 eps), limit) z          h_r = ||theta_max - theta_min|| ||phi|| + B_d m_d
    m_d = ||xi|| sqrt(1 + x1^2 + x2eq^2) + 1,   psi_f = ||xi||^2 / (4 beta_f^2)

then ``theta_hat += dt Proj(Gamma phi z)`` clipped to the bounds and (AFRC) ``lambda_hat +=
dt k_f (psi_f z^2 - gamma_f (lambda_hat - lambda_0))``, capped at ``fuzzy_gain_limit`` when
one is set (see :mod:`dz_control.controllers.adaptive`).

Gains block (float64, shape ``(A_SIZE,)``), at the offsets ``A_*``::

    A_FUZZY      1.0 for AFRC (u_f and the lambda adaptation), 0.0 for ARC
    A_JOINT      index of the tracked joint (the model's actuated joint)
    A_KZ         k_z (1/s)                       A_KA        k_a (N m s/rad)
    A_GAMMA      diag(Gamma), 3 entries (-)
    A_THMIN      theta_min, 3 entries: J (kg m^2), B (N m s/rad), T_d (N m)
    A_THMAX      theta_max, 3 entries            A_TH0       theta_0, 3 entries
    A_BETA_F     beta_f (-)      A_KF  k_f (-)   A_GAMMA_F   gamma_f (-)   A_LAMBDA0  lambda_0 (-)
    A_EPS        eps (N m)       A_BD  B_d (N m)
    A_EFFORT_LIMIT       |u| cap (N m), 0 = off
    A_GAIN_LIMIT         cap of h_r^2/(4 eps) (N m s/rad), 0 = off
    A_TWO        2.0: the exponent of the NumPy code's scalar ``x ** 2`` (see below)
    A_PSI_DEN    4 beta_f^2 (-), as ``4.0 * beta_f ** 2`` (C ``pow``)
    A_SPAN       ||theta_max - theta_min|| (:func:`bound_span`)
    A_LAMBDA_MAX cap of lambda_hat (-), 0 = off (``fuzzy_gain_limit``)

The last two are constants of the run, formed once when the block is packed rather than per
sample (a ``pow`` and a square root of the roughly 30 libm calls of a sample); the values are
bitwise those formed per sample before.

State block (float64, shape ``(AS_SIZE,)``): ``theta_hat`` (3 entries, SI units of
``theta``) at :data:`AS_THETA`, ``lambda_hat`` (-) at :data:`AS_LAMBDA`, then a work area of 7
entries (the fuzzy basis) at :data:`AS_WORK`.

Signals (:data:`SIGNALS`, written to ``sig[0:8]``): ``theta_hat_1..3`` and ``lambda_hat``
(the estimates the sample used, before the adaptation), ``z`` (rad/s), ``u_a``, ``u_f``,
``u_r`` (N m).

Agreement with NumPy: the scalar ``x ** 2`` of the NumPy code (``xi_norm ** 2``,
``beta_f ** 2``) is C ``pow``, so it is ``pow_(x, g[A_TWO])`` here (a literal 2.0 would be
folded to ``x * x``); ``theta_hat @ phi`` and the norms are OpenBLAS's fused ``ddot``
(:mod:`~dz_control.kernels.npops`); the fuzzy basis's ``np.exp`` is NumPy's own SIMD
routine on AVX-512 builds, 1 ulp off glibc's ``exp`` for ~5 % of arguments, so ``u_f``,
``u_r``, ``u`` and the adapted ``lambda_hat`` agree with NumPy within 1e-15 relative (measured
< 9e-16) rather than bitwise; ``z``, ``u_a`` and ``theta_hat`` are bitwise. Like the NumPy code,
a ``|z|`` above ~5e16 gives the uniform basis (the centres vanish in ``0.1 z - c``) and one
above ~1e155 gives NaN (the square overflows).
"""
from __future__ import annotations

import math

import numpy as np

from dz_control.kernels.npops import dot, fma, np_clip, np_minimum, pow_
from dz_plant.kernels.jit import kernel

__all__ = ['A_LAMBDA_MAX', 'AS_LAMBDA', 'bound_span', 'AS_SIZE', 'AS_THETA', 'AS_WORK', 'A_SIZE',
           'FUZZY_N', 'FUZZY_SCALE', 'FUZZY_WIDTH', 'N_SIGNALS', 'SIGNALS', 'adaptive_reset', 'adaptive_step',
           'fuzzy_basis', 'project']

# -- gains block ----------------------------------------------------------------------------
A_FUZZY, A_JOINT, A_KZ, A_KA = range(4)
A_GAMMA, A_THMIN, A_THMAX, A_TH0 = 4, 7, 10, 13
A_BETA_F, A_KF, A_GAMMA_F, A_LAMBDA0, A_EPS, A_BD = range(16, 22)
A_EFFORT_LIMIT, A_GAIN_LIMIT, A_TWO, A_PSI_DEN, A_SPAN, A_LAMBDA_MAX = range(22, 28)
A_SIZE = 28
# -- state block ----------------------------------------------------------------------------
AS_THETA, AS_LAMBDA, AS_WORK = 0, 3, 4
AS_SIZE = 11
#: Signal names, in the order of ``AdaptiveRobust.signals()``.
SIGNALS = ('theta_hat_1', 'theta_hat_2', 'theta_hat_3', 'lambda_hat', 'z', 'u_a', 'u_f', 'u_r')
N_SIGNALS = 8
# -- fuzzy basis (eq. 45): 7 Gaussians centred at i - 4 in units of FUZZY_SCALE z -----------
FUZZY_N = 7
FUZZY_SCALE = 0.1
FUZZY_WIDTH = 0.4247
#: ``2 h^2`` as the NumPy code forms it (CPython's ``pow`` for ``h ** 2``).
_FUZZY_DEN = 2.0 * FUZZY_WIDTH ** 2


@kernel
def fuzzy_basis(z: float, xi: np.ndarray) -> None:
    """Normalized fuzzy basis ``xi(z)`` of eq. 45 into ``xi[0:7]`` (sums to 1).

    ``log mu_i = -(0.1 z - (i - 4))^2 / (2 h^2)``, ``xi = exp(log mu - max log mu) / sum``:
    the log-domain normalization keeps a large ``|z|`` (every ``mu_i`` underflows) on the
    nearest outer rule instead of ``0/0``. A NaN or infinite ``z`` gives NaN.
    """
    top = 0.0
    for i in range(FUZZY_N):
        d = FUZZY_SCALE * z - (i - 3.0)        # centres i - 4 for i = 1..7
        lm = -(d * d) / _FUZZY_DEN
        xi[i] = lm
        if i == 0 or lm > top or lm != lm:     # np.max: a NaN propagates
            top = lm
    total = 0.0
    for i in range(FUZZY_N):
        w = math.exp(xi[i] - top)
        xi[i] = w
        total += w
    for i in range(FUZZY_N):
        xi[i] = xi[i] / total


@kernel
def bound_span(theta_min: np.ndarray, theta_max: np.ndarray) -> float:
    """``||theta_max - theta_min||`` of the 3 bounds (units of ``theta``): a sequential FMA
    chain of the squares, then the square root (the norm as :func:`adaptive_step` formed it
    per sample before it became a packed constant)."""
    span = 0.0
    for i in range(3):
        d = theta_max[i] - theta_min[i]
        span = fma(d, d, span)
    return math.sqrt(span)


@kernel
def project(theta: float, update: float, lo: float, hi: float) -> float:
    """Discontinuous projection (eq. 13) of one component: 0 for an update pointing out of
    ``[lo, hi]`` at (or beyond) a bound, the update otherwise."""
    if (theta >= hi and update > 0.0) or (theta <= lo and update < 0.0):
        return 0.0
    return update


@kernel
def adaptive_reset(g: np.ndarray, s: np.ndarray) -> None:
    """Estimates back to ``theta_0`` and ``lambda_0``; the work area zeroed."""
    for i in range(3):
        s[AS_THETA + i] = g[A_TH0 + i]
    s[AS_LAMBDA] = g[A_LAMBDA0]
    for i in range(FUZZY_N):
        s[AS_WORK + i] = 0.0


@kernel
def adaptive_step(g: np.ndarray, s: np.ndarray, x1: float, x2: float, x_d: float,
                  xd_dot: float, xd_ddot: float, dt: float, sig: np.ndarray) -> float:
    """Effort ``u`` (N m) for one sample of period ``dt`` (s), then adapt the estimates in ``s``.

    Args:
        g: Gains block; s: state block (mutated); see the module docstring.
        x1, x2: Measured position (rad) and velocity (rad/s) of the tracked joint.
        x_d, xd_dot, xd_ddot: Reference sample (rad, rad/s, rad/s^2).
        dt: Sample period (s).
        sig: Receives the 8 signals (:data:`SIGNALS`).
    """
    k_z = g[A_KZ]
    two = g[A_TWO]
    th0, th1, th2 = s[AS_THETA], s[AS_THETA + 1], s[AS_THETA + 2]
    lam = s[AS_LAMBDA]
    e = x1 - x_d
    de = x2 - xd_dot
    z = de + k_z * e
    x2eq = xd_dot - k_z * e
    dx2eq = xd_ddot - k_z * de
    phi0, phi1, phi2 = -dx2eq, -x2, 1.0

    u_a = -g[A_KA] * z - fma(th2, phi2, fma(th1, phi1, th0 * phi0))   # theta_hat @ phi

    xi = s[AS_WORK:AS_WORK + FUZZY_N]
    fuzzy_basis(z, xi)
    xi_norm = math.sqrt(dot(xi, xi, FUZZY_N))
    psi_f = pow_(xi_norm, two) / g[A_PSI_DEN]
    fuzzy = g[A_FUZZY] != 0.0
    u_f = -lam * psi_f * z if fuzzy else 0.0

    theta_span = g[A_SPAN]
    m_d = xi_norm * math.sqrt(1.0 + x1 * x1 + x2eq * x2eq) + 1.0
    phi_norm = math.sqrt(fma(phi2, phi2, fma(phi1, phi1, phi0 * phi0)))
    h_r = theta_span * phi_norm + g[A_BD] * m_d
    k_r = h_r * h_r / (4.0 * g[A_EPS])
    limit = g[A_GAIN_LIMIT]
    if limit > 0.0:
        k_r = np_minimum(k_r, limit)
    u_r = -k_r * z

    u = u_a + u_f + u_r
    limit = g[A_EFFORT_LIMIT]
    if limit > 0.0:
        u = np_clip(u, -limit, limit)

    sig[0] = th0
    sig[1] = th1
    sig[2] = th2
    sig[3] = lam
    sig[4] = z
    sig[5] = u_a
    sig[6] = u_f
    sig[7] = u_r

    # Explicit Euler over the sample period, after the control used the current estimates.
    for i, phi_i in enumerate((phi0, phi1, phi2)):
        lo, hi = g[A_THMIN + i], g[A_THMAX + i]
        theta = s[AS_THETA + i]
        update = project(theta, g[A_GAMMA + i] * phi_i * z, lo, hi)
        s[AS_THETA + i] = np_clip(theta + dt * update, lo, hi)
    if fuzzy:
        lam = lam + dt * g[A_KF] * (psi_f * z * z - g[A_GAMMA_F] * (lam - g[A_LAMBDA0]))
        limit = g[A_LAMBDA_MAX]
        if limit > 0.0:
            lam = np_minimum(lam, limit)
        s[AS_LAMBDA] = lam
    return u
