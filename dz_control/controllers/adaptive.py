"""Adaptive robust (ARC) and adaptive fuzzy robust (AFRC) control of the PMSM (paper 002).

Wang & Wang, IJCAS 14(2) 2016, eqs. 12-46 (SPEC section 2). With ``e = x1 - x_d``::

    z      = e' + k_z e                      x2eq = x_d' - k_z e,  x2eq' = x_d'' - k_z e'
    phi    = [-x2eq', -x2, 1]
    u_a    = -k_a z - theta_hat^T phi        theta_hat' = Proj(Gamma phi z)          (eqs. 29, 44)
    u_f    = -lambda_hat psi_f z             lambda_hat' = k_f (psi_f z^2
                                                        - gamma_f (lambda_hat - lambda_0)) (31, 32)
    u_r    = -h_r^2 z / (4 eps)              h_r = ||theta_max - theta_min|| ||phi|| + B_d m_d (40)
    m_d    = ||xi|| ||[1, x1, x2eq]|| + 1                                                   (27)

AFRC sends ``u = u_a + u_f + u_r``; ARC is the same law without the fuzzy term, ``u_a + u_r``
(paper 002 section 4.3: "ARC controller is designed as u = u_a + u_r"). Both are one class,
:class:`AdaptiveRobust`, switched by the class attribute ``fuzzy``.

Discrete-time choices (the paper gives continuous laws and a 2 kHz loop):

* ``e'`` uses the measured (differenced) velocity, ``e' = x2 - x_d'``, as the rig does.
* The control of sample ``k`` uses the estimates of sample ``k``; the adaptation laws are then
  integrated over the sample period with explicit Euler (``dt Gamma phi z`` per sample).
* The discontinuous projection (eq. 13) freezes a component sitting at a bound whose update points
  outward; an Euler step can still overshoot a bound from inside, so the result is also clipped
  to ``[theta_min, theta_max]`` (property P1 of eq. 14 holds at every sample).
* ``lambda_hat(0) = lambda_0``: the paper gives no initial value; ``lambda_0`` is its nominal.
* ``B_d`` (the bound of the lumped uncertainty ``d`` of eq. 27) is not printed; the default
  0.5 N m covers our plant's friction (0.3 N m breakaway), cogging (0.03 N m) and disturbance
  (0.07 N m peak) with margin.
* ARC keeps the same ``h_r`` (including ``B_d m_d`` with the fuzzy basis in ``m_d``), so ARC
  differs from AFRC by ``u_f`` only: the paper uses "the same controller parameters when they
  have the same physical meanings".
* ``effort_limit`` (N m, 0 = off) optionally clips ``u``; the paper has none (it says input
  saturation can be ignored), the DAC saturates at +-10 V anyway (about +-370 N m).
* ``robust_gain_limit`` (N m per unit of ``z``, i.e. N m s/rad; 0 = off) optionally caps
  ``h_r^2 / (4 eps)``. The robust gain grows with ``||phi||^2`` and ``phi`` contains
  ``k_z e'``, so a large velocity error raises the loop gain quadratically; in a 2 kHz loop that
  is a positive feedback from error to gain which can leave the discrete stability region. The
  paper does not cap it (default 0). Measured: with the printed values the PMSM scenario leaves
  the region after ~0.16 s and ends in a +-10 V bang-bang limit cycle; the linearized loop (ZOH,
  backward-difference velocity) is stable for a total gain on ``z`` below ~76 at
  ``theta_hat_1 = 0.06``, so ``config/pmsm.yaml`` caps ``k_r`` at 40 (test_adaptive.py).
* ``m_d`` (eq. 27) prints ``[1, x1, x_eq]``; we read ``x_eq`` as ``x2eq``, the only such symbol.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dz_control.controllers.base import Controller, MeasuredState
from dz_control.reference import ReferenceSample
from dz_plant.errors import ParameterError
from dz_plant.models.base import validate_params

__all__ = ['AFRC', 'ARC', 'AdaptiveRobust', 'AdaptiveRobustGains', 'FUZZY_CENTERS',
           'FUZZY_SCALE', 'FUZZY_WIDTH', 'fuzzy_basis', 'project']

#: Membership centres ``i - 4``, ``i = 1..7`` (eq. 45), in units of ``FUZZY_SCALE z``.
FUZZY_CENTERS: NDArray[np.float64] = np.arange(1, 8, dtype=float) - 4.0
#: Input scale ``g = 0.1`` of eq. 45 (so the centres sit at ``z = -30, -20, ..., 30``).
FUZZY_SCALE = 0.1
#: Width ``h = 0.4247`` of eq. 45.
FUZZY_WIDTH = 0.4247


def _pos(default: float, doc: str, exclusive: bool = True) -> Any:
    return field(default=default, metadata={'doc': doc, 'min': 0.0, 'min_exclusive': exclusive})


@dataclass(frozen=True)
class AdaptiveRobustGains:
    """Gains of ARC/AFRC (``gains.*``); defaults are paper 002's printed values (section 4.3).

    Erratum: the paper prints ``theta_min = [0.02, 1.0, 0.1]``, ``theta_max = [0.06, 3.0, -0.1]``;
    the third bounds are swapped (``min > max``), we use ``theta_3 in [-0.1, 0.1]``.
    """

    k_z: float = _pos(1000.0, 'sliding-variable gain k_z in z = e\' + k_z e (1/s)')
    k_a: float = _pos(0.5, 'adaptive-term feedback gain k_a (N m s/rad per unit z)')
    gamma: tuple[float, float, float] = field(
        default=(0.1, 3.5, 0.2), metadata={'doc': 'adaptation rates diag(Gamma) (-)'})
    theta_min: tuple[float, float, float] = field(
        default=(0.02, 1.0, -0.1),
        metadata={'doc': 'lower bounds of [J (kg m^2), B (N m s/rad), T_d nominal (N m)]'})
    theta_max: tuple[float, float, float] = field(
        default=(0.06, 3.0, 0.1),
        metadata={'doc': 'upper bounds of [J (kg m^2), B (N m s/rad), T_d nominal (N m)]'})
    theta_0: tuple[float, float, float] = field(
        default=(0.04, 1.5, 0.0), metadata={'doc': 'initial estimates theta_hat(0) (SI)'})
    beta_f: float = _pos(0.5, 'fuzzy design parameter beta_f in psi_f = ||xi||^2/(4 beta_f^2)')
    k_f: float = _pos(5.0, 'fuzzy adaptation rate k_f (-)')
    gamma_f: float = _pos(1.0, 'fuzzy leakage gamma_f (-)')
    lambda_0: float = _pos(1.5, 'fuzzy nominal lambda_0 = lambda_hat(0) (-)', False)
    eps: float = _pos(1.0, 'robust design parameter eps in u_r = -h_r^2 z/(4 eps) (N m)')
    b_d: float = _pos(0.5, 'bound B_d of the lumped uncertainty d, eq. 27 (N m)', False)
    effort_limit: float = _pos(0.0, 'clip |u| to this effort, 0 = no limit (N m)', False)
    robust_gain_limit: float = _pos(
        0.0, 'cap of the robust gain h_r^2/(4 eps), 0 = no cap (N m per unit z)', False)

    def __post_init__(self) -> None:
        for name in ('gamma', 'theta_min', 'theta_max', 'theta_0'):
            value = getattr(self, name)
            if len(value) != 3 or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                    for v in value):
                raise ParameterError(f'gains.{name} must be 3 finite numbers, got {value!r}')
        if not all(g > 0.0 for g in self.gamma):
            raise ParameterError(f'gains.gamma must be > 0, got {list(self.gamma)}')
        for i, (lo, hi) in enumerate(zip(self.theta_min, self.theta_max)):
            if not lo < hi:
                raise ParameterError(
                    f'gains.theta_min[{i}] must be < gains.theta_max[{i}], got {lo} >= {hi}')
            if not lo <= self.theta_0[i] <= hi:
                raise ParameterError(
                    f'gains.theta_0[{i}] must lie in [{lo}, {hi}], got {self.theta_0[i]}')


def fuzzy_basis(z: ArrayLike) -> NDArray[np.float64]:
    """Normalized fuzzy basis ``xi(z)`` of eq. 45 (7 Gaussian memberships), sums to 1.

    ``mu_i(z) = exp(-(0.1 z - (i - 4))^2 / (2 * 0.4247^2))``; ``xi_i = mu_i / sum_j mu_j``. The
    normalization is done in the log domain so that a large ``|z|`` (all ``mu_i`` underflow)
    still gives the nearest outer rule instead of ``0/0``.

    Args:
        z: Sliding variable, shape ``(...)`` (a scalar for one run, ``(N,)`` for a batch).

    Returns:
        ``xi``, shape ``(..., 7)``.
    """
    log_mu = -(FUZZY_SCALE * np.asarray(z, dtype=float)[..., None] - FUZZY_CENTERS) ** 2 / (
        2.0 * FUZZY_WIDTH ** 2)
    w = np.exp(log_mu - log_mu.max(axis=-1, keepdims=True))
    return w / w.sum(axis=-1, keepdims=True)


def project(theta: ArrayLike, update: ArrayLike, lo: ArrayLike,
            hi: ArrayLike) -> NDArray[np.float64]:
    """Discontinuous projection ``Proj_theta(update)`` of eq. 13, componentwise.

    Returns 0 for a component at (or beyond) its upper bound whose update is positive, or at its
    lower bound whose update is negative, and the update otherwise.
    """
    theta = np.asarray(theta, dtype=float)
    update = np.asarray(update, dtype=float)
    outward = ((theta >= hi) & (update > 0.0)) | ((theta <= lo) & (update < 0.0))
    return np.where(outward, 0.0, update)


class AdaptiveRobust(Controller):
    """ARC/AFRC of paper 002; ``fuzzy`` selects the fuzzy term ``u_f`` (see module docstring).

    The tracked joint is the model's actuated joint (joint 0 without a model): the PMSM has one.
    """

    name: ClassVar[str] = 'afrc'
    params_type: ClassVar[type] = AdaptiveRobustGains
    fuzzy: ClassVar[bool] = True
    params: AdaptiveRobustGains

    def reset(self) -> None:
        """Estimates back to ``theta_0`` and ``lambda_0``.

        For one run the estimates are ``(3,)`` and a float; in a batch (:mod:`dz_control.batch`)
        they become ``(N, 3)`` and ``(N,)`` at the first step, by broadcasting against the state.
        """
        self.theta_hat = np.array(self.params.theta_0, dtype=float)
        lam = np.array(self.params.lambda_0, dtype=float)
        self.lambda_hat = float(lam) if lam.ndim == 0 else lam
        self._signals: dict[str, Any] = {}

    def set_params(self, params: Any) -> None:
        """Replace the gains, keeping the estimates (clipped into the new bounds)."""
        validate_params(params, prefix='gains')
        self.params = params
        self.theta_hat = np.clip(self.theta_hat, params.theta_min, params.theta_max)

    def step(self, state: MeasuredState, ref: ReferenceSample, dt: float) -> Any:
        """Effort ``u`` (N m) for one sample of period ``dt`` (s), then adapt the estimates.

        Batch-capable: with ``state.position`` and ``state.velocity`` of shape
        ``(N, n_joints)`` the law runs for ``N`` runs at once and returns ``u`` of shape
        ``(N,)``; every scalar gain may then be an array of shape ``(N,)`` (one value per run).
        One run (shape ``(n_joints,)``) returns a float, as before. Both use the same
        operations row by row (``np.vecdot`` is the 1-D ``dot``/``norm`` per row), so a batch
        row reproduces the single run bit for bit.
        """
        p = self.params
        joint = self.model.actuated_joint if self.model is not None else 0
        position = np.asarray(state.position, dtype=float)
        batch = position.ndim > 1
        x1 = position[..., joint]
        x2 = np.asarray(state.velocity, dtype=float)[..., joint]
        if not batch:
            # Python floats keep the one-run path (2 kHz in the node) cheap.
            x1, x2 = float(x1), float(x2)
        e = x1 - ref.position
        de = x2 - ref.velocity
        z = de + p.k_z * e
        x2eq = ref.velocity - p.k_z * e
        dx2eq = ref.acceleration - p.k_z * de
        phi = np.stack(np.broadcast_arrays(-dx2eq, -x2, 1.0), -1) if batch else np.array([-dx2eq, -x2, 1.0])

        u_a = -p.k_a * z - (np.vecdot(self.theta_hat, phi) if batch
                            else float(self.theta_hat @ phi))

        xi = fuzzy_basis(z)
        xi_norm = np.sqrt(np.vecdot(xi, xi)) if batch else float(np.linalg.norm(xi))
        psi_f = xi_norm ** 2 / (4.0 * p.beta_f ** 2)
        if self.fuzzy:
            u_f = -self.lambda_hat * psi_f * z
        else:
            u_f = np.zeros(np.shape(z)) if batch else 0.0

        theta_span = _norm(np.subtract(p.theta_max, p.theta_min))
        m_d = xi_norm * (np.sqrt if batch else math.sqrt)(1.0 + x1 * x1 + x2eq * x2eq) + 1.0
        phi_norm = np.sqrt(np.vecdot(phi, phi)) if batch else float(np.linalg.norm(phi))
        h_r = theta_span * phi_norm + p.b_d * m_d
        k_r = h_r * h_r / (4.0 * p.eps)
        limit = p.robust_gain_limit
        if not isinstance(limit, (int, float)) or limit > 0.0:
            k_r = np.where(np.greater(limit, 0.0), np.minimum(k_r, limit), k_r)
        u_r = -k_r * z

        u = u_a + u_f + u_r
        limit = p.effort_limit
        if not isinstance(limit, (int, float)) or limit > 0.0:
            u = np.where(np.greater(limit, 0.0), np.clip(u, -limit, limit), u)

        shape = np.shape(z)

        def out(v: Any) -> Any:
            # A float per signal for one run; an (N,) array each in a batch.
            return np.broadcast_to(v, shape) if batch else float(v)

        self._signals = {
            'theta_hat_1': out(self.theta_hat[..., 0]),
            'theta_hat_2': out(self.theta_hat[..., 1]),
            'theta_hat_3': out(self.theta_hat[..., 2]), 'lambda_hat': out(self.lambda_hat),
            'z': out(z), 'u_a': out(u_a), 'u_f': out(u_f), 'u_r': out(u_r),
        }

        # Explicit Euler over the sample period, after the control used the current estimates.
        lo, hi = p.theta_min, p.theta_max
        z_col = z[..., None] if batch else z
        update = project(self.theta_hat, np.asarray(p.gamma) * phi * z_col, lo, hi)
        self.theta_hat = np.clip(self.theta_hat + dt * update, lo, hi)
        if self.fuzzy:
            self.lambda_hat = self.lambda_hat + dt * p.k_f * (
                psi_f * z * z - p.gamma_f * (self.lambda_hat - p.lambda_0))
            if not batch:
                self.lambda_hat = float(self.lambda_hat)
        return np.asarray(u, dtype=float) if batch else float(u)

    def signals(self) -> dict[str, Any]:
        """``theta_hat_1..3``, ``lambda_hat``, ``z``, ``u_a``, ``u_f``, ``u_r`` of the last step."""
        return dict(self._signals)


def _norm(a: ArrayLike) -> Any:
    """Euclidean norm over the last axis; ``np.vecdot`` is the 1-D ``dot`` per row, so a batch
    row equals the one-run ``np.linalg.norm`` exactly."""
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        return float(np.linalg.norm(a))
    return np.sqrt(np.vecdot(a, a))


class AFRC(AdaptiveRobust):
    """Adaptive fuzzy robust control, ``u = u_a + u_f + u_r`` (paper 002, C1, C2, C4)."""

    name: ClassVar[str] = 'afrc'
    fuzzy: ClassVar[bool] = True


class ARC(AdaptiveRobust):
    """Adaptive robust control, ``u = u_a + u_r``: AFRC without the fuzzy term (paper 002, C3)."""

    name: ClassVar[str] = 'arc'
    fuzzy: ClassVar[bool] = False
