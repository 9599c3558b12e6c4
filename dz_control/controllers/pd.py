"""PD regulators of the pendulum angle, paper 000 (Rubio et al. 2013), SPEC section 3.

Both act with the effort on the actuated joint (cart force or arm torque, joint 0) and regulate
the pendulum angle (joint 1), as the paper does::

    u = -K_p e12 - K_d e22 + m_1(q, q') - K sign(e22),   e12 = x12 - x_d12,  e22 = x22 - x_d22

* :class:`PDGravity` (``pd_gravity``): PD with gravity compensation (Lewis et al.), ``m_1 = g_1``,
  ``K = 0``, ``K_p = 400``, ``K_d = 20``; used with ``inverse: none``.
* :class:`PDDZ` (``pddz``): eq. 18, ``m_1 = n_hat_1 = n_1`` of Lemma 2 computed from the nominal
  model, ``K_p = 200``, ``K_d = 20``, ``K = 0.01``; used with ``inverse: nonsmooth`` (eq. 17).

Decisions where the paper is loose:

* The gravity term. The paper writes ``+ g2`` (example 1) or ``G = g1`` (example 2). A gravity
  compensation is ``G(q)`` projected on the actuated joint, so we use ``g_1``, which is 0 for
  both pendulums (gravity acts on the unactuated angle only): PD is then a plain PD. Using ``g_2``
  instead would add ``-m g l sin th``, under 0.1 % of ``K_p th`` for these parameters.
* The velocity error. The paper regulates (``x_d2 = 0``) and writes ``x22``; we use
  ``e22 = x22 - x_d22``, identical for a set point.
* The joints. The law is the paper's: the regulated joint is the unactuated one of the nominal
  two-joint model (the pendulum), so the controller needs a pendulum model; the scenario's
  ``regulated_joint: 1`` must name the same joint for the logged error.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from dz_control.controllers.base import KernelController, MeasuredState
from dz_control.reference import ReferenceSample
from dz_control.kernels import pd as _k
from dz_control.packing import pd_block
from dz_plant.errors import ParameterError
from dz_plant.models.base import PlantModel
from dz_plant.models.pendulum import PendulumModel

__all__ = ['PDDZ', 'PDDZGains', 'PDGravity', 'PDGravityGains', 'pd_law']


def _gain(default: float, doc: str, exclusive: bool = True) -> float:
    return field(default=default, metadata={'min': 0.0, 'min_exclusive': exclusive, 'doc': doc})


@dataclass(frozen=True)
class PDGravityGains:
    """Gains of the PD with gravity compensation (paper 000 section 5)."""

    k_p: float = _gain(400.0, 'proportional gain K_p on the pendulum angle [N/rad or N m/rad]')
    k_d: float = _gain(20.0, 'derivative gain K_d on the pendulum rate [N s/rad or N m s/rad]')


@dataclass(frozen=True)
class PDDZGains:
    """Gains of the PDDZ (paper 000 eq. 18 and section 5)."""

    k_p: float = _gain(200.0, 'proportional gain K_p on the pendulum angle [N/rad or N m/rad]')
    k_d: float = _gain(20.0, 'derivative gain K_d on the pendulum rate [N s/rad or N m s/rad]')
    k_sign: float = _gain(0.01, 'gain K of -K sign(x22), >= the bound of n_hat_1 - n_1 [N or N m]',
                          exclusive=False)


def pd_law(error: Any, error_rate: Any, k_p: Any, k_d: Any, model_term: Any,
           k_sign: Any) -> dict[str, Any]:
    """``u = -k_p e - k_d e' + model_term - k_sign sign(e')`` and its parts (the kernel
    :func:`dz_control.kernels.pd.pd_law`), elementwise: scalars give floats, arrays give arrays.

    Args:
        error: Angle error ``e12`` (rad).
        error_rate: Rate error ``e22`` (rad/s).
        k_p: Proportional gain (effort/rad).
        k_d: Derivative gain (effort s/rad).
        model_term: ``g_1`` or ``n_hat_1`` (effort units).
        k_sign: Gain of the sign term (effort units), 0 for the plain PD.

    Returns:
        ``{'u', 'p_term', 'd_term', 'model_term', 'sign_term'}`` (effort units).
    """
    u, p_term, d_term, sign_term = np.vectorize(_k.pd_law, otypes=[float] * 4)(
        error, error_rate, k_p, k_d, model_term, k_sign)
    if np.ndim(u) == 0:
        u, p_term, d_term, sign_term = float(u), float(p_term), float(d_term), float(sign_term)
    return {'u': u, 'p_term': p_term, 'd_term': d_term, 'model_term': model_term,
            'sign_term': sign_term}


class _PendulumPD(KernelController):
    """Shared step of the two PD variants (the kernel :func:`dz_control.kernels.pd.pd_step`)."""

    #: Angle error and rate error, ``u``, and the P, D, model and sign terms.
    signal_names: ClassVar[tuple[str, ...]] = _k.SIGNALS

    def __init__(self, params: Any | None = None, model: PlantModel | None = None) -> None:
        if not isinstance(model, PendulumModel):
            got = None if model is None else model.name
            raise ParameterError(
                f'controller {self.name} needs a pendulum nominal model (model: cart_pendulum or '
                f'furuta), got {got!r}')
        self.pendulum: PendulumModel = model
        self.actuated = model.actuated_joint
        self.regulated = 1 - model.actuated_joint
        super().__init__(params, model)

    @property
    def gains_block(self) -> NDArray[np.float64]:
        """The kernel's gains block of :attr:`params` and the nominal model."""
        return pd_block(self.name, self.params, self.pendulum)

    def step(self, state: MeasuredState, ref: ReferenceSample, dt: float) -> float:
        """Desired effort on the actuated joint (N or N m) for one sample."""
        u = _k.pd_step(self._g, np.asarray(state.position, dtype=float),
                       np.asarray(state.velocity, dtype=float), ref.position, ref.velocity,
                       self._sig)
        self._stepped = True
        return float(u)



class PDGravity(_PendulumPD):
    """PD with gravity compensation, ``u = -K_p e12 - K_d e22 + g_1`` (apply with no inverse)."""

    name: ClassVar[str] = 'pd_gravity'
    params_type: ClassVar[type] = PDGravityGains


class PDDZ(_PendulumPD):
    """PDDZ, eq. 18: ``u = -K_p e12 - K_d e22 + n_hat_1 - K sign(e22)`` (apply with NSI, eq. 17)."""

    name: ClassVar[str] = 'pddz'
    params_type: ClassVar[type] = PDDZGains
