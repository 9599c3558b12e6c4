"""PID position loop with a dead-zone pre-compensator: what a drive engineer writes first.

The law, on the actuated joint ``j`` of the nominal model (error ``e = x_j - x_d``, rate
error ``e' = x_j' - x_d'``)::

    u_pid = -k_p e - k_i integral(e) dt - k_d e' + k_ff x_d''
    u     = u_pid + b_comp sat(u_pid / band)

``sat`` clips to [-1, 1]: outside the small band ``|u_pid| <= band`` the pre-compensator adds
``+-b_comp`` (the effort the dead-zone swallows), inside it blends linearly through zero, so
the command is continuous and a zero demand stays zero. Run it with ``inverse: none`` (the
volts are ``u / m``; the pre-compensator is then the whole compensation) or with the package's
inverses on top to compare.

The law is one numba kernel, :func:`pd_precomp_law`, written once: dz_servo compiles it into
its sample, loop and batch engine (a :class:`~dz_control.controllers.base.CompiledController`),
and :meth:`step` calls it from Python. :class:`PDPrecompStepwise` is the same law kept out of
the compiled loop, run through ``step`` sample by sample as a plug-in in plain Python is (see
dz_servo's ``docs/PLUGINS.md`` for what each path costs).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from dz_control.controllers.base import CompiledController
from dz_control.packing import params_block
from dz_plant.kernels.jit import kernel

__all__ = ['PDPrecomp', 'PDPrecompGains', 'PDPrecompStepwise', 'pd_precomp_law']

#: Gains block: the joint, then the fields of PDPrecompGains in their order.
G_JOINT, G_KP, G_KI, G_KD, G_KFF, G_BCOMP, G_BAND, G_ILIM = range(8)
#: State block: the error integral (rad s).
S_INTEGRAL = 0


def _gain(default: float, doc: str, lo: float = 0.0, hi: float | None = None) -> Any:
    meta: dict[str, Any] = {'min': lo, 'doc': doc}
    if hi is not None:
        meta['max'] = hi
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class PDPrecompGains:
    """The ``gains.*`` parameters: each field's ``doc`` says what it is and ends with its unit
    in brackets, ``min``/``max`` are checked as the built-in gains' are."""

    k_p: float = _gain(400.0, 'proportional gain on the position error [N m/rad]', 0.0, 1e6)
    k_i: float = _gain(2000.0, 'integral gain on the position error [N m/(rad s)]', 0.0, 1e6)
    k_d: float = _gain(6.0, 'derivative gain on the rate error [N m s/rad]', 0.0, 1e4)
    k_ff: float = _gain(0.0, 'feed-forward gain on the reference acceleration (an inertia '
                        'estimate) [kg m^2]', 0.0, 1e3)
    b_comp: float = _gain(3.0, 'pre-compensation effort added outside the band, about the '
                          'dead-zone breakpoint times its slope [N m]', 0.0, 1e3)
    band: float = _gain(0.05, 'half-width of the band through zero inside which the '
                        'pre-compensation blends linearly [N m]', 1e-9, 1e3)
    integral_limit: float = _gain(0.1, 'anti-windup clamp of the error integral [rad s]',
                                  0.0, 1e3)


@kernel
def pd_precomp_law(g: np.ndarray, cs: np.ndarray, t: float, position: np.ndarray,
                   velocity: np.ndarray, x_d: float, xd_dot: float, xd_ddot: float, dt: float,
                   sig: np.ndarray) -> float:
    """Desired effort ``u`` (N m) of one sample (module docstring) on the gains block ``g``
    (:data:`G_JOINT` ...), advancing the integral ``cs[S_INTEGRAL]`` (rad s) over ``dt`` (s);
    writes ``u_pid``, ``u_comp`` (N m) and the integral to ``sig``."""
    j = int(g[G_JOINT])
    e = position[j] - x_d
    e_rate = velocity[j] - xd_dot
    limit = g[G_ILIM]
    cs[S_INTEGRAL] = min(max(cs[S_INTEGRAL] + e * dt, -limit), limit)
    accel = xd_ddot if xd_ddot == xd_ddot else 0.0  # NaN: no acceleration given
    u_pid = -g[G_KP] * e - g[G_KI] * cs[S_INTEGRAL] - g[G_KD] * e_rate + g[G_KFF] * accel
    u_comp = g[G_BCOMP] * min(max(u_pid / g[G_BAND], -1.0), 1.0)
    sig[0] = u_pid
    sig[1] = u_comp
    sig[2] = cs[S_INTEGRAL]
    return u_pid + u_comp


class PDPrecomp(CompiledController):
    """PID position loop + dead-zone pre-compensator (module docstring) on the nominal model's
    actuated joint (joint 0 without a model)."""

    name: ClassVar[str] = 'pd_precomp'
    params_type: ClassVar[type] = PDPrecompGains
    kernel: ClassVar[Any] = pd_precomp_law
    #: ``u_pid`` and ``u_comp`` (N m) and the error integral (rad s) of the last step.
    signal_names: ClassVar[tuple[str, ...]] = ('u_pid', 'u_comp', 'integral')
    state_size: ClassVar[int] = 1

    @property
    def gains_block(self) -> NDArray[np.float64]:
        """``[joint, k_p, k_i, k_d, k_ff, b_comp, band, integral_limit]``."""
        return np.concatenate([[self.joints_read - 1.0], params_block(self.params)])


class PDPrecompStepwise(PDPrecomp):
    """:class:`PDPrecomp` kept out of the compiled loop: ``step`` per sample, the path of a
    plug-in written in plain Python (to measure and test that path with the same law)."""

    name: ClassVar[str] = 'pd_precomp_stepwise'
    in_loop: ClassVar[bool] = False
