"""The control kernels' blocks built from the Python objects (gains dataclasses, models, the
reference, the estimates): plain Python, a layer above :mod:`dz_control.kernels`.

:func:`pack_control` turns a :class:`~dz_control.config.ControlLaw` (its ``controller`` with
``params`` and ``model``, ``inverse``, ``estimate``, ``k_dz``, ``reference``,
``regulated_joint``) into the constants ``cc`` and the state ``cs`` of
:func:`dz_control.kernels.control.control_step` (layouts in that module's docstring and in
the block modules). Values are copied as they are: every derived quantity (``2 h^2``,
``4 beta_f^2``, ``||theta_max - theta_min||``, the exponents) is formed in the kernels.

The law is read by attribute (this module imports neither :mod:`dz_control.config` nor the
controller classes, so that those may call the kernels).
"""
from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dz_control.kernels import adaptive as ka
from dz_control.kernels import pd as kp
from dz_control.kernels.control import (CC_CONTROLLER, CC_GAINS, CC_HEADER, CC_INV, CC_INVERSE,
                                        CC_NGAINS, CC_NPOS, CC_NSIG, CC_NVEL, CC_REF,
                                        CC_REGULATED, CONTROLLER_IDS, CS_SIZE, OUT_HEADER,
                                        PLUGIN, control_reset)
from dz_control.kernels.inverse import INVERSE_IDS, I_SIZE
from dz_control.reference import reference_block
from dz_plant.errors import ParameterError
from dz_plant.kernels.pendulum import CART, CART_PARAMS, FURUTA, FURUTA_PARAMS

__all__ = ['adaptive_block', 'backstepping_block', 'controller_block', 'inverse_block',
           'new_output', 'pack_control', 'params_block', 'pd_block', 'reset_state',
           'signal_names']

_PENDULUMS = {'cart_pendulum': (CART, CART_PARAMS), 'furuta': (FURUTA, FURUTA_PARAMS)}
_F64 = NDArray[np.float64]


def inverse_block(estimate: Any, k_dz: float) -> _F64:
    """``[m_p, b_p, m_n, b_n, k_dz]`` from a :class:`~dz_control.inverse.DeadZoneEstimate`."""
    out = np.empty(I_SIZE)
    out[:] = (estimate.m_p, estimate.b_p, estimate.m_n, estimate.b_n, k_dz)
    return out


def pd_block(name: str, params: Any, model: Any) -> _F64:
    """PD gains block (:mod:`dz_control.kernels.pd`) of ``pd_gravity`` or ``pddz`` with the
    nominal pendulum ``model`` (``cart_pendulum`` or ``furuta``)."""
    if model is None or model.name not in _PENDULUMS:
        raise ParameterError(f'controller {name} needs a pendulum nominal model, got '
                             f'{None if model is None else model.name!r}')
    kind, fields = _PENDULUMS[model.name]
    values = [float(getattr(model.params, f)) for f in fields]
    pddz = name == 'pddz'
    head = np.zeros(kp.P_HEADER)
    head[kp.P_KP] = params.k_p
    head[kp.P_KD] = params.k_d
    head[kp.P_KSIGN] = params.k_sign if pddz else 0.0
    head[kp.P_TERM] = kp.TERM_N_VECTOR if pddz else kp.TERM_GRAVITY
    head[kp.P_KIND] = kind
    head[kp.P_ACTUATED] = model.actuated_joint
    head[kp.P_NPARAMS] = len(values)
    return np.concatenate([head, values])


def backstepping_block(params: Any) -> _F64:
    """``[n, Theta, g_1 .. g_n]`` (:mod:`dz_control.kernels.backstepping`)."""
    return np.array([len(params.g), params.theta, *params.g], dtype=float)


def adaptive_block(params: Any, joint: int, fuzzy: bool) -> _F64:
    """ARC/AFRC gains block (:mod:`dz_control.kernels.adaptive`)."""
    g = np.zeros(ka.A_SIZE)
    g[ka.A_FUZZY] = 1.0 if fuzzy else 0.0
    g[ka.A_JOINT] = joint
    g[ka.A_KZ] = params.k_z
    g[ka.A_KA] = params.k_a
    g[ka.A_GAMMA:ka.A_GAMMA + 3] = params.gamma
    g[ka.A_THMIN:ka.A_THMIN + 3] = params.theta_min
    g[ka.A_THMAX:ka.A_THMAX + 3] = params.theta_max
    g[ka.A_TH0:ka.A_TH0 + 3] = params.theta_0
    g[ka.A_BETA_F] = params.beta_f
    g[ka.A_KF] = params.k_f
    g[ka.A_GAMMA_F] = params.gamma_f
    g[ka.A_LAMBDA0] = params.lambda_0
    g[ka.A_EPS] = params.eps
    g[ka.A_BD] = params.b_d
    g[ka.A_EFFORT_LIMIT] = params.effort_limit
    g[ka.A_GAIN_LIMIT] = params.robust_gain_limit
    g[ka.A_LAMBDA_MAX] = params.fuzzy_gain_limit
    g[ka.A_TWO] = 2.0
    g[ka.A_PSI_DEN] = 4.0 * float(params.beta_f) ** 2   # a Python float's ** is C pow
    g[ka.A_SPAN] = ka.bound_span(g[ka.A_THMIN:ka.A_THMIN + 3], g[ka.A_THMAX:ka.A_THMAX + 3])
    return g


def params_block(params: Any) -> _F64:
    """The fields of a gains dataclass in their order as float64, tuples flattened (the
    default gains block of a plug-in's kernel)."""
    values: list[float] = []
    for f in dataclasses.fields(params):
        v = getattr(params, f.name)
        values.extend(v if isinstance(v, tuple) else (v,))
    return np.array(values, dtype=float)


def controller_block(controller: Any) -> tuple[int, _F64, int, int]:
    """``(id, gains block, positions read, velocities read)`` of a controller object: a
    built-in, or a plug-in with a kernel (``CompiledController``, read by attribute)."""
    if getattr(controller, 'kernel', None) is not None:
        n = int(controller.joints_read)
        return PLUGIN, np.ascontiguousarray(controller.gains_block, dtype=float), n, n
    name = controller.name
    if name not in CONTROLLER_IDS:
        raise ParameterError(f'no kernel for controller {name!r}')
    params, model = controller.params, controller.model
    if name in ('pd_gravity', 'pddz'):
        return CONTROLLER_IDS[name], pd_block(name, params, model), 2, 2
    if name == 'backstepping':
        return CONTROLLER_IDS[name], backstepping_block(params), len(params.g), 0
    joint = model.actuated_joint if model is not None else 0
    return (CONTROLLER_IDS[name], adaptive_block(params, joint, bool(controller.fuzzy)),
            joint + 1, joint + 1)


def signal_names(controller: Any) -> tuple[str, ...]:
    """The names of ``out[OUT_HEADER:]``, in the order of the controller's ``signals()``."""
    if getattr(controller, 'kernel', None) is not None:
        return tuple(controller.signal_names)
    name = controller.name
    if name in ('pd_gravity', 'pddz'):
        return kp.SIGNALS
    if name == 'backstepping':
        return tuple(f'zeta_{i + 1}' for i in range(len(controller.params.g))) + ('alpha',)
    return ka.SIGNALS


def pack_control(law: Any) -> tuple[_F64, _F64]:
    """``(cc, cs)`` of a control law, the state reset (``theta_hat = theta_0``, ...).

    Raises:
        ParameterError: for a controller, inverse or reference without a kernel.
    """
    ctrl_id, gains, npos, nvel = controller_block(law.controller)
    if law.inverse not in INVERSE_IDS:
        raise ParameterError(f'no kernel for inverse {law.inverse!r}')
    ref = reference_block(law.reference)
    inv = inverse_block(law.estimate, law.k_dz)
    head = np.zeros(CC_HEADER)
    head[CC_CONTROLLER] = ctrl_id
    head[CC_INVERSE] = INVERSE_IDS[law.inverse]
    head[CC_REGULATED] = law.regulated_joint
    head[CC_NPOS] = max(npos, int(law.regulated_joint) + 1)
    head[CC_NVEL] = nvel
    head[CC_NSIG] = len(signal_names(law.controller))
    head[CC_REF] = CC_HEADER
    head[CC_INV] = CC_HEADER + ref.size
    head[CC_GAINS] = CC_HEADER + ref.size + inv.size
    head[CC_NGAINS] = gains.size
    cc = np.concatenate([head, ref, inv, gains])
    cs = np.zeros(CS_SIZE)
    reset_state(cc, cs)
    return cc, cs


def reset_state(cc: _F64, cs: _F64) -> None:
    """The state block back to its initial values (``theta_hat = theta_0``, ``lambda_hat =
    lambda_0`` for ARC/AFRC; zeros otherwise)."""
    control_reset(cc, cs)


def new_output(cc: _F64) -> _F64:
    """A zeroed ``out`` array of the length the law writes."""
    return np.zeros(OUT_HEADER + int(cc[CC_NSIG]))
