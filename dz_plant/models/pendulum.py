"""Underactuated two-link pendulums of paper 000 (Rubio et al. 2013), SPEC section 3.

Both models are written in robot form with the actuator on the first coordinate::

    M(q) q'' + C(q, q') q' + G(q) + B q' = [u, 0]^T,    x = [q1, q2, q1', q2']

* :class:`CartPendulum` (``cart_pendulum``): ``q = [cart position x (m), pendulum angle th (rad)]``,
  ``u`` a force on the cart (N).
* :class:`Furuta` (``furuta``): ``q = [arm angle th0 (rad), pendulum angle th1 (rad)]``, ``u`` a
  torque on the arm (N m).

The pendulum angle is measured from the upright vertical; ``th = 0`` is the (unstable) upright
equilibrium, ``G2 = -m g l sin th`` as printed.

Sign convention (SPEC 'Sign trap'). The paper prints ``m12 = +m l cos th`` and regulates the angle
with ``u = -K_p e12 - K_d x22 + ...``. With a positive force pushing ``+x`` that law *destabilizes*
the upright pendulum (positive coupling needs positive feedback from the angle to the force). We
therefore measure the pendulum angle positive in the sense *opposite* to ``+x`` for the cart, and
opposite to increasing arm angle for Furuta, i.e.::

    cart:   m12 = -m l cos th                 (bob at x - l sin th, height l cos th)
    Furuta: m12 = -m1 l1 L0 cos th1

This is the printed physics with the angle axis mirrored (``M11``, ``M22`` and ``G`` are even/odd
in ``th`` exactly as printed), and it is the convention in which the printed gains stabilize the
upright pendulum (tested in ``test/unit/test_pendulum.py``).

Coriolis matrix. The printed ``C`` matrices contain copy errors (the Furuta eq. 31 repeats the
cart's M), so ``C`` is derived from ``M`` by the Christoffel symbols of the first kind,
:func:`christoffel_coriolis`; with this ``C``, ``M' - 2 C`` is skew-symmetric and the energy
``q'^T M q' / 2 + V(q)`` is conserved when ``u = 0`` and ``B = 0``.

Lemma 2 of the paper (eqs. 12-16) rewrites the model as ``M q'' = -C_bar q' - N(q, q') + u`` with
``C_bar`` "such that ``M' - 2 C_bar`` is skew-symmetric" and ``N = G + (C - C_bar) q'``. The
paper's examples (eqs. 29, 31) pick ``C_bar = M'/2`` (``c_bar12 = c_bar21 = -(1/2) m l sin th th'``
for the cart), for which ``M' - 2 C_bar = 0``. We use the same choice for both models, so
``C - C_bar`` is skew-symmetric and, for the cart, ``n_1 = -(1/2) m l sin(th) th'^2`` in the
paper's sign (the extraction drops the square; it is ``+(1/2) m l sin(th) th'^2`` in ours). Viscous
friction ``B q'``, zero by default, is part of ``N`` too: it is neither Coriolis nor inertia.

Physics parameters are the paper's values (section 5). Note they are unusual: the cart pendulum's
``I = 0.5 kg m^2`` dwarfs ``m l^2 = 9e-4 kg m^2`` and ``m g l = 0.06 N m``, so the pendulum falls
very slowly (open-loop time constant ``sqrt(I/(m g l)) ~ 9 s``) and the cart moves metres to
tilt it. The printed figures (``x11`` rising to 10-15) agree with that.
"""
from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from dz_plant.models.base import PlantModel

__all__ = ['CartPendulum', 'CartPendulumParams', 'Furuta', 'FurutaParams', 'PendulumModel',
           'christoffel_coriolis']


def _pos(default: float, doc: str, exclusive: bool = False) -> float:
    return field(default=default, metadata={'min': 0.0, 'min_exclusive': exclusive, 'doc': doc})


def _symmetric2(m11: NDArray[np.float64] | float, m12: NDArray[np.float64],
                m22: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """Assemble ``[[m11, m12], [m12, m22]]`` with shape ``(..., 2, 2)`` (cheaper than np.stack)."""
    out = np.empty(np.shape(m12) + (2, 2))
    out[..., 0, 0] = m11
    out[..., 0, 1] = m12
    out[..., 1, 0] = m12
    out[..., 1, 1] = m22
    return out


def christoffel_coriolis(dm_dq: NDArray[np.float64],
                         qd: NDArray[np.float64]) -> NDArray[np.float64]:
    """Coriolis/centripetal matrix from the gradient of the inertia matrix.

    ``C_kj = sum_i c_ijk qd_i`` with the Christoffel symbols
    ``c_ijk = (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) / 2``. For any symmetric ``M(q)`` this makes
    ``M' - 2 C`` skew-symmetric.

    Args:
        dm_dq: ``dm_dq[..., i, k, j] = dM_kj / dq_i``, shape ``(..., n, n, n)``.
        qd: Generalized velocities, shape ``(..., n)``.

    Returns:
        ``C``, shape ``(..., n, n)``, in the units of ``M`` per second.
    """
    m_dot = np.einsum('...ikj,...i->...kj', dm_dq, qd)   # sum_i dM_kj/dq_i qd_i = M'
    cross = np.einsum('...jki,...i->...kj', dm_dq, qd)   # sum_i dM_ki/dq_j qd_i
    grad = np.einsum('...kij,...i->...kj', dm_dq, qd)    # sum_i dM_ij/dq_k qd_i
    return 0.5 * (m_dot + cross - grad)


class PendulumModel(PlantModel):
    """Shared robot-form machinery of the two pendulums: each model supplies ``M``, ``dM/dq``
    and the potential; Coriolis, Lemma 2's ``N``, dynamics and energy are derived here once.
    """

    joint_kinds: ClassVar[tuple[str, ...]]
    state_names: ClassVar[tuple[str, ...]]
    position_index: ClassVar[tuple[int, ...]] = (0, 1)
    velocity_index: ClassVar[tuple[int | None, ...]] = (2, 3)
    actuated_joint: ClassVar[int] = 0

    # -- per-model terms ---------------------------------------------------------------------
    @abstractmethod
    def mass_matrix(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Inertia matrix ``M(q)``, shape ``(..., 2, 2)`` (kg, kg m or kg m^2 entries)."""

    @abstractmethod
    def mass_matrix_gradient(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """``dM/dq``, shape ``(..., 2, 2, 2)``, element ``[..., i, k, j] = dM_kj/dq_i``."""

    def potential(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """``V = m g l cos th`` (J) of the pendulum on joint 1, shape ``(...)``, zero at
        ``th = pi/2``; both models name its mass, length and ``g`` alike."""
        p = self.params
        return p.pendulum_mass * p.gravity * p.pendulum_length * np.cos(np.asarray(q)[..., 1])

    def gravity(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """``G(q) = dV/dq = [0, -m g l sin th]`` (N or N m), as printed, shape ``(..., 2)``."""
        p = self.params
        th = np.asarray(q, dtype=float)[..., 1]
        g2 = -p.pendulum_mass * p.gravity * p.pendulum_length * np.sin(th)
        out = np.zeros(np.shape(g2) + (2,))
        out[..., 1] = g2
        return out

    def default_initial_state(self) -> NDArray[np.float64]:
        """Joint 0 at rest at 0, pendulum at rest tilted 0.1 rad (where the paper's figures
        start)."""
        return np.array([0.0, 0.1, 0.0, 0.0])

    @property
    @abstractmethod
    def damping(self) -> NDArray[np.float64]:
        """Diagonal viscous friction ``B``, shape ``(2,)`` (N s/m or N m s/rad)."""

    # -- derived terms -----------------------------------------------------------------------
    def coriolis(self, q: NDArray[np.float64], qd: NDArray[np.float64]) -> NDArray[np.float64]:
        """Christoffel ``C(q, q')``, shape ``(..., 2, 2)``."""
        return christoffel_coriolis(self.mass_matrix_gradient(q), qd)

    def coriolis_bar(self, q: NDArray[np.float64], qd: NDArray[np.float64]) -> NDArray[np.float64]:
        """Lemma 2's ``C_bar = M'/2`` (the paper's choice in eqs. 29, 31), shape ``(..., 2, 2)``."""
        return 0.5 * np.einsum('...ikj,...i->...kj', self.mass_matrix_gradient(q), qd)

    def n_vector(self, q: NDArray[np.float64], qd: NDArray[np.float64]) -> NDArray[np.float64]:
        """Lemma 2's ``N(q, q') = G(q) + (C - C_bar) q' + B q'``, shape ``(..., 2)``.

        With it the model reads ``M q'' = -C_bar q' - N + [u, 0]``; the PDDZ controller uses the
        actuated entry ``n_1``.
        """
        qd = np.asarray(qd, dtype=float)
        c_tilde = self.coriolis(q, qd) - self.coriolis_bar(q, qd)
        return self.gravity(q) + np.einsum('...kj,...j->...k', c_tilde, qd) + self.damping * qd

    def coriolis_vector(self, q: NDArray[np.float64],
                        qd: NDArray[np.float64]) -> NDArray[np.float64]:
        """``C(q, q') q'`` without forming ``C``: ``M' q' - [q'^T (dM/dq_k) q' / 2]_k``.

        The identity holds for the Christoffel ``C`` of any ``M``; it costs two contractions
        instead of three, which matters in the RK4 inner loop. Shape ``(..., 2)``.
        """
        dm = self.mass_matrix_gradient(q)
        m_dot_qd = np.einsum('...ikj,...i,...j->...k', dm, qd, qd)
        quad = np.einsum('...kij,...i,...j->...k', dm, qd, qd)
        return m_dot_qd - 0.5 * quad

    def dynamics(self, t: float, x: NDArray[np.float64], u: NDArray[np.float64] | float,
                 x_delayed: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """``x' = [q', M^-1 ([u, 0] - C q' - G - B q')]``.

        Args:
            t: Time (s), unused (autonomous apart from ``u``).
            x: ``[q1, q2, q1', q2']``, shape ``(..., 4)``.
            u: Effort on the actuated joint (N or N m), broadcast against ``x[..., 0]``.
            x_delayed: Unused.

        Returns:
            ``x'``, shape ``(..., 4)``.
        """
        x = np.asarray(x, dtype=float)
        q, qd = x[..., :2], x[..., 2:]
        rhs = -self.coriolis_vector(q, qd) - self.gravity(q) - self.damping * qd
        rhs[..., self.actuated_joint] += u
        m = self.mass_matrix(q)
        # Closed-form 2x2 solve: np.linalg.solve's per-call overhead dominated the inner loop.
        m11, m12, m22 = m[..., 0, 0], m[..., 0, 1], m[..., 1, 1]
        det = m11 * m22 - m12 * m12
        out = np.empty(x.shape)
        out[..., :2] = qd
        out[..., 2] = (m22 * rhs[..., 0] - m12 * rhs[..., 1]) / det
        out[..., 3] = (m11 * rhs[..., 1] - m12 * rhs[..., 0]) / det
        return out

    def kinetic_energy(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``q'^T M(q) q' / 2`` (J), shape ``(...)``."""
        q, qd = x[..., :2], x[..., 2:]
        return 0.5 * np.einsum('...k,...kj,...j->...', qd, self.mass_matrix(q), qd)

    def energy(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Total mechanical energy, kinetic plus potential (J), shape ``(...)``."""
        x = np.asarray(x, dtype=float)
        return self.kinetic_energy(x) + self.potential(x[..., :2])


# -- inverted cart pendulum -------------------------------------------------------------------
@dataclass(frozen=True)
class CartPendulumParams:
    """Inverted cart pendulum (paper 000 section 5.1); SI units."""

    pendulum_inertia: float = _pos(0.5, 'pendulum inertia I (kg m^2), paper 000 sec. 5.1')
    cart_mass: float = _pos(0.136729, 'cart mass M_c (kg), paper 000 sec. 5.1', True)
    pendulum_mass: float = _pos(0.040691, 'pendulum mass m (kg), paper 000 sec. 5.1', True)
    pendulum_length: float = _pos(0.15, 'pendulum length l (m), paper 000 sec. 5.1', True)
    gravity: float = _pos(9.81, 'gravitational acceleration g (m/s^2)')
    cart_damping: float = _pos(0.0, 'viscous friction of the cart (N s/m); the paper has none')
    pendulum_damping: float = _pos(
        0.0, 'viscous friction of the pendulum joint (N m s/rad); the paper has none')


class CartPendulum(PendulumModel):
    """Inverted cart pendulum, ``q = [x (m), th (rad)]``, force on the cart.

    ``M = [[M_c + m, -m l cos th], [-m l cos th, I + m l^2]]``, ``V = m g l cos th`` (our sign
    convention, see the module docstring).
    """

    name: ClassVar[str] = 'cart_pendulum'
    params_type: ClassVar[type] = CartPendulumParams
    state_names: ClassVar[tuple[str, ...]] = ('x', 'theta', 'x_dot', 'theta_dot')
    joint_names: ClassVar[tuple[str, ...]] = ('cart', 'pendulum')
    joint_kinds: ClassVar[tuple[str, ...]] = ('prismatic', 'revolute')
    effort_unit: ClassVar[str] = 'N'
    params: CartPendulumParams

    def mass_matrix(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """See :meth:`PendulumModel.mass_matrix`."""
        p = self.params
        th = np.asarray(q, dtype=float)[..., 1]
        m12 = -p.pendulum_mass * p.pendulum_length * np.cos(th)
        m11 = p.cart_mass + p.pendulum_mass
        m22 = p.pendulum_inertia + p.pendulum_mass * p.pendulum_length ** 2
        return _symmetric2(m11, m12, m22)

    def mass_matrix_gradient(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Only ``dM12/dth = m l sin th`` is non-zero."""
        p = self.params
        th = np.asarray(q, dtype=float)[..., 1]
        out = np.zeros(th.shape + (2, 2, 2))
        d12 = p.pendulum_mass * p.pendulum_length * np.sin(th)
        out[..., 1, 0, 1] = d12
        out[..., 1, 1, 0] = d12
        return out

    @property
    def damping(self) -> NDArray[np.float64]:
        """``[cart_damping, pendulum_damping]``."""
        return np.array([self.params.cart_damping, self.params.pendulum_damping])


# -- Furuta pendulum ---------------------------------------------------------------------------
@dataclass(frozen=True)
class FurutaParams:
    """Furuta (rotary inverted) pendulum (paper 000 section 5.2); SI units."""

    arm_inertia: float = _pos(0.5, 'arm inertia I0 (kg m^2), paper 000 sec. 5.2')
    pendulum_inertia: float = _pos(0.5, 'pendulum inertia J1 (kg m^2), paper 000 sec. 5.2')
    pendulum_mass: float = _pos(0.24, 'pendulum mass m1 (kg), paper 000 sec. 5.2', True)
    # The printed M has no m2 term: the arm's own inertia is taken to be part of I0.
    arm_mass: float = _pos(0.34, 'arm mass m2 (kg); not in the printed M (part of I0), unused')
    arm_length: float = _pos(0.293, 'arm length L0 (m), paper 000 sec. 5.2', True)
    pendulum_length: float = _pos(0.28, 'pendulum length l1 (m), paper 000 sec. 5.2', True)
    gravity: float = _pos(9.81, 'gravitational acceleration g (m/s^2)')
    arm_damping: float = _pos(0.0, 'viscous friction of the arm joint (N m s/rad); paper: none')
    pendulum_damping: float = _pos(
        0.0, 'viscous friction of the pendulum joint (N m s/rad); paper: none')


class Furuta(PendulumModel):
    """Furuta pendulum, ``q = [th0 (rad), th1 (rad)]``, torque on the arm.

    ``M = [[I0 + m1 (L0^2 + l1^2 sin^2 th1), -m1 l1 L0 cos th1], [., J1 + m1 l1^2]]``,
    ``V = m1 g l1 cos th1`` (our sign convention, see the module docstring).
    """

    name: ClassVar[str] = 'furuta'
    params_type: ClassVar[type] = FurutaParams
    state_names: ClassVar[tuple[str, ...]] = ('theta0', 'theta1', 'theta0_dot', 'theta1_dot')
    joint_names: ClassVar[tuple[str, ...]] = ('arm', 'pendulum')
    joint_kinds: ClassVar[tuple[str, ...]] = ('revolute', 'revolute')
    effort_unit: ClassVar[str] = 'N m'
    params: FurutaParams

    def mass_matrix(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """See :meth:`PendulumModel.mass_matrix`."""
        p = self.params
        th = np.asarray(q, dtype=float)[..., 1]
        m11 = p.arm_inertia + p.pendulum_mass * (
            p.arm_length ** 2 + p.pendulum_length ** 2 * np.sin(th) ** 2)
        m12 = -p.pendulum_mass * p.pendulum_length * p.arm_length * np.cos(th)
        m22 = p.pendulum_inertia + p.pendulum_mass * p.pendulum_length ** 2
        return _symmetric2(m11, m12, m22)

    def mass_matrix_gradient(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """``dM11/dth1 = m1 l1^2 sin 2th1``, ``dM12/dth1 = m1 l1 L0 sin th1``; nothing on th0."""
        p = self.params
        th = np.asarray(q, dtype=float)[..., 1]
        out = np.zeros(th.shape + (2, 2, 2))
        out[..., 1, 0, 0] = p.pendulum_mass * p.pendulum_length ** 2 * np.sin(2.0 * th)
        d12 = p.pendulum_mass * p.pendulum_length * p.arm_length * np.sin(th)
        out[..., 1, 0, 1] = d12
        out[..., 1, 1, 0] = d12
        return out

    @property
    def damping(self) -> NDArray[np.float64]:
        """``[arm_damping, pendulum_damping]``."""
        return np.array([self.params.arm_damping, self.params.pendulum_damping])
