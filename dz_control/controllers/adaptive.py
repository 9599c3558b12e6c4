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
* ``fuzzy_gain_limit`` (0 = off) caps ``lambda_hat``, which the paper leaves free: its
  leakage bounds it only at ``lambda_0 + psi_f z^2 / gamma_f``, so a velocity error that makes
  ``|z|`` large for a while (``z`` holds ``k_z e`` with ``k_z = 1000``) raises the gain on ``z``
  past the discrete stability limit above, the loop chatters at the DAC's +-10 V, ``|z|`` stays
  large and ``lambda_hat`` climbs on. Seen in realtime when the loop ran late (processes
  unplaced, late ticks 14-18%; session 10): ``lambda_hat`` 1.5 -> 97,000 within 2.2 s,
  ``u`` to -7.5e5 N m, while ``|e|`` stayed under the 0.05 rad following-error limit, so
  nothing faulted. ``config/pmsm.yaml`` caps it at 10: with ``psi_f <= 1`` (the basis is
  normalized, ``4 beta_f^2 = 1``), the gain on ``z`` is at most ``k_a + k_r + lambda_hat
  psi_f = 0.5 + 40 + 10``, two thirds of the ~76 limit, and ``lambda_hat`` keeps room to
  adapt to 6-7 times its nominal. In the nominal runs ``lambda_hat`` stays at 1.50-1.51
  (C1-C4, 10 s offline), so the cap changes none of the paper's figures.
* ``m_d`` (eq. 27) prints ``[1, x1, x_eq]``; we read ``x_eq`` as ``x2eq``, the only such symbol.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dz_control.controllers.base import KernelController, MeasuredState
from dz_control.reference import ReferenceSample
from dz_plant.errors import ParameterError
from dz_control.kernels import adaptive as _k
from dz_control.kernels.adaptive import AS_LAMBDA, AS_SIZE, AS_THETA, FUZZY_N, FUZZY_SCALE, FUZZY_WIDTH
from dz_control.packing import adaptive_block
from dz_plant.models.base import validate_params

__all__ = ['AFRC', 'ARC', 'AdaptiveRobust', 'AdaptiveRobustGains', 'FUZZY_CENTERS',
           'FUZZY_SCALE', 'FUZZY_WIDTH', 'fuzzy_basis', 'project']

#: Membership centres ``i - 4``, ``i = 1..7`` (eq. 45), in units of ``FUZZY_SCALE z``.
FUZZY_CENTERS: NDArray[np.float64] = np.arange(1, FUZZY_N + 1, dtype=float) - 4.0


#: The units of theta = (J, B, T_d nominal).
_THETA = '[kg m^2, N m s/rad, N m]'


def _pos(default: float, doc: str, exclusive: bool = True) -> Any:
    return field(default=default, metadata={'doc': doc, 'min': 0.0, 'min_exclusive': exclusive})


@dataclass(frozen=True)
class AdaptiveRobustGains:
    """Gains of ARC/AFRC (``gains.*``); defaults are paper 002's printed values (section 4.3).

    Erratum: the paper prints ``theta_min = [0.02, 1.0, 0.1]``, ``theta_max = [0.06, 3.0, -0.1]``;
    the third bounds are swapped (``min > max``), we use ``theta_3 in [-0.1, 0.1]``.
    """

    k_z: float = _pos(1000.0, 'sliding-variable gain k_z in z = e\' + k_z e [1/s]')
    k_a: float = _pos(0.5, 'adaptive-term feedback gain k_a [N m s/rad]')
    gamma: tuple[float, float, float] = field(
        default=(0.1, 3.5, 0.2),
        metadata={'doc': 'adaptation rates diag(Gamma) of theta = (J, B, T_d nominal) [unitless]'})
    theta_min: tuple[float, float, float] = field(
        default=(0.02, 1.0, -0.1),
        metadata={'doc': f'lower bounds of the estimates theta = (J, B, T_d nominal) {_THETA}'})
    theta_max: tuple[float, float, float] = field(
        default=(0.06, 3.0, 0.1),
        metadata={'doc': f'upper bounds of the estimates theta = (J, B, T_d nominal) {_THETA}'})
    theta_0: tuple[float, float, float] = field(
        default=(0.04, 1.5, 0.0),
        metadata={'doc': f'initial estimates theta_hat(0) of (J, B, T_d nominal) {_THETA}'})
    beta_f: float = _pos(
        0.5, 'fuzzy design parameter beta_f in psi_f = ||xi||^2/(4 beta_f^2) [unitless]')
    k_f: float = _pos(5.0, 'fuzzy adaptation rate k_f [unitless]')
    gamma_f: float = _pos(1.0, 'fuzzy leakage gamma_f [unitless]')
    lambda_0: float = _pos(1.5, 'fuzzy nominal lambda_0 = lambda_hat(0) [unitless]', False)
    eps: float = _pos(1.0, 'robust design parameter eps in u_r = -h_r^2 z/(4 eps) [N m]')
    b_d: float = _pos(0.5, 'bound B_d of the lumped uncertainty d, eq. 27 [N m]', False)
    effort_limit: float = _pos(0.0, 'clip |u| to this effort, 0 = no limit [N m]', False)
    robust_gain_limit: float = _pos(
        0.0, 'cap of the robust gain h_r^2/(4 eps), 0 = no cap [N m s/rad]', False)
    fuzzy_gain_limit: float = _pos(
        0.0, 'cap of the fuzzy gain lambda_hat (AFRC), 0 = no cap [unitless]', False)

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

    ``mu_i(z) = exp(-(0.1 z - (i - 4))^2 / (2 * 0.4247^2))``; ``xi_i = mu_i / sum_j mu_j``,
    normalized in the log domain so that a large ``|z|`` (all ``mu_i`` underflow) still gives
    the nearest outer rule instead of ``0/0`` (the kernel
    :func:`dz_control.kernels.adaptive.fuzzy_basis`).

    Args:
        z: Sliding variable, shape ``(...)``.

    Returns:
        ``xi``, shape ``(..., 7)``.
    """
    z = np.asarray(z, dtype=float)
    out = np.empty((z.size, FUZZY_N))
    for i, value in enumerate(z.ravel()):
        _k.fuzzy_basis(float(value), out[i])
    return out.reshape(z.shape + (FUZZY_N,))


def project(theta: ArrayLike, update: ArrayLike, lo: ArrayLike,
            hi: ArrayLike) -> NDArray[np.float64]:
    """Discontinuous projection ``Proj_theta(update)`` of eq. 13, componentwise (the kernel
    :func:`dz_control.kernels.adaptive.project`): 0 for a component at (or beyond) its upper
    bound whose update is positive, or at its lower bound whose update is negative."""
    return np.vectorize(_k.project, otypes=[float])(theta, update, lo, hi)


class AdaptiveRobust(KernelController):
    """ARC/AFRC of paper 002; ``fuzzy`` selects the fuzzy term ``u_f`` (see module docstring).

    The law is the kernel :func:`dz_control.kernels.adaptive.adaptive_step`; the estimates live
    in :attr:`state` (the kernel's state block), which a :class:`~dz_control.config.ControlLaw`
    shares. The tracked joint is the model's actuated joint (joint 0 without a model).
    """

    name: ClassVar[str] = 'afrc'
    params_type: ClassVar[type] = AdaptiveRobustGains
    fuzzy: ClassVar[bool] = True
    #: ``theta_hat_1..3``, ``lambda_hat``, ``z``, ``u_a``, ``u_f``, ``u_r``.
    signal_names: ClassVar[tuple[str, ...]] = _k.SIGNALS
    params: AdaptiveRobustGains

    def __init__(self, params: Any | None = None, model: Any | None = None) -> None:
        #: The kernel's state block: ``theta_hat`` (3), ``lambda_hat``, work area.
        self.state = np.zeros(AS_SIZE)
        super().__init__(params, model)

    @property
    def joint(self) -> int:
        """The tracked joint."""
        return self.model.actuated_joint if self.model is not None else 0

    @property
    def gains_block(self) -> NDArray[np.float64]:
        """The kernel's gains block of :attr:`params`."""
        return self._g

    @property
    def theta_hat(self) -> NDArray[np.float64]:
        """Estimates ``[J, B, T_d]`` (a view into :attr:`state`)."""
        return self.state[AS_THETA:AS_THETA + 3]

    @theta_hat.setter
    def theta_hat(self, value: ArrayLike) -> None:
        self.state[AS_THETA:AS_THETA + 3] = value

    @property
    def lambda_hat(self) -> float:
        """Fuzzy estimate ``lambda_hat``."""
        return float(self.state[AS_LAMBDA])

    @lambda_hat.setter
    def lambda_hat(self, value: float) -> None:
        self.state[AS_LAMBDA] = value

    def reset(self) -> None:
        """Estimates back to ``theta_0`` and ``lambda_0``."""
        self._g = adaptive_block(self.params, self.joint, self.fuzzy)
        _k.adaptive_reset(self._g, self.state)
        self._stepped = False

    def set_params(self, params: Any) -> None:
        """Replace the gains, keeping the estimates (clipped into the new bounds)."""
        validate_params(params, prefix='gains')
        self.params = params
        self._g = adaptive_block(params, self.joint, self.fuzzy)
        self.theta_hat = np.clip(self.theta_hat, params.theta_min, params.theta_max)

    def step(self, state: MeasuredState, ref: ReferenceSample, dt: float) -> float:
        """Effort ``u`` (N m) for one sample of period ``dt`` (s), then adapt the estimates."""
        joint = self.joint
        u = _k.adaptive_step(self._g, self.state, float(state.position[joint]),
                             float(state.velocity[joint]), ref.position, ref.velocity,
                             ref.acceleration, float(dt), self._sig)
        self._stepped = True
        return float(u)



class AFRC(AdaptiveRobust):
    """Adaptive fuzzy robust control, ``u = u_a + u_f + u_r`` (paper 002, C1, C2, C4)."""

    name: ClassVar[str] = 'afrc'
    fuzzy: ClassVar[bool] = True


class ARC(AdaptiveRobust):
    """Adaptive robust control, ``u = u_a + u_r``: AFRC without the fuzzy term (paper 002, C3)."""

    name: ClassVar[str] = 'arc'
    fuzzy: ClassVar[bool] = False
