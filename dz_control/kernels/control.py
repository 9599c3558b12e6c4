"""One sample of the control law: reference, controller, inverse (``ControlLaw.compute``).

:func:`control_step` samples the reference at ``t``, runs the controller named by its id
(:data:`CONTROLLER_IDS`) for the effort ``u`` (N m or N), maps ``u`` through the inverse
dead-zone to the voltage (V), and forms the tracking error ``position[regulated] - x_d``.

Three arrays carry everything (each array argument costs about 0.2 us from Python, so the
blocks are flat and dispatch is by integer id):

* ``cc`` (constants), float64: a header of :data:`CC_HEADER` entries (offsets ``CC_*``)::

      CC_CONTROLLER  controller id (CONTROLLER_IDS; PLUGIN for a plug-in's compiled law)
      CC_INVERSE     inverse id (dz_control.kernels.inverse.INVERSE_IDS)
      CC_REGULATED   joint the error is formed on (ControlLaw.regulated_joint)
      CC_NPOS        positions the law reads (position must be at least this long)
      CC_NVEL        velocities the law reads
      CC_NSIG        number of controller signals
      CC_REF         offset of the reference block (dz_control.kernels.reference)
      CC_INV         offset of the inverse block (dz_control.kernels.inverse)
      CC_GAINS       offset of the controller's gains block (pd, backstepping, adaptive or
                     a plug-in's own, dz_control.controllers.base.CompiledController)
      CC_NGAINS      its length

  then the three blocks at the offsets the header gives;
* ``cs`` (state), float64, shape ``(CS_SIZE,)`` or longer: the adaptive laws' state block
  (``theta_hat`` (3), ``lambda_hat``, a work area of 7; :mod:`dz_control.kernels.adaptive`);
  unused (zeros) by the stateless laws; a plug-in's state in its own layout (at least
  ``CS_SIZE`` long);
* ``out``, float64, shape ``(OUT_HEADER + n_signals,)``: ``[voltage (V), effort u (N m or N),
  x_d, x_d', error]``, then the controller's signals in the order its ``signals()`` dict
  lists them (:func:`dz_control.packing.signal_names`).

:func:`control_step` returns a status: :data:`STATUS_OK`, or the sum of
:data:`STATUS_EFFORT` (the effort or the voltage is not finite) and :data:`STATUS_STATE` (an
adaptive estimate is not finite), with every output written as the NumPy code would; or
:data:`STATUS_LAYOUT` alone (unknown id, or an array shorter than the layout needs), with
nothing written. It never raises.
"""
from __future__ import annotations

import math

import numpy as np

from dz_control.kernels.adaptive import (A_JOINT, AS_LAMBDA, AS_SIZE, AS_THETA, adaptive_reset,
                                         adaptive_step)
from dz_control.kernels.backstepping import backstepping_step
from dz_control.kernels.inverse import I_SIZE, SMOOTH, apply_inverse_block
from dz_control.kernels.pd import pd_step
from dz_control.kernels.reference import reference_sample
from dz_plant.kernels.jit import inline_kernel, kernel

__all__ = ['AFRC', 'ARC', 'BACKSTEPPING', 'CC_HEADER', 'CONTROLLER_IDS', 'CS_SIZE', 'LAW_IDS',
           'OUT_HEADER', 'PDDZ', 'PD_GRAVITY', 'PLUGIN', 'STATUS_EFFORT', 'STATUS_LAYOUT',
           'STATUS_OK', 'STATUS_STATE', 'builtin_effort', 'control_reset', 'control_sample',
           'control_step', 'law_effort', 'layout_ok']

#: Controller ids (the ``controller`` parameter).
PD_GRAVITY, PDDZ, BACKSTEPPING, ARC, AFRC = range(1, 6)
#: The id of a plug-in's compiled law (one per compiled loop: :mod:`dz_control.kernels.compiled`).
PLUGIN = 6
CONTROLLER_IDS = {'pd_gravity': PD_GRAVITY, 'pddz': PDDZ, 'backstepping': BACKSTEPPING,
                  'arc': ARC, 'afrc': AFRC}
# -- constants header -----------------------------------------------------------------------
CC_CONTROLLER, CC_INVERSE, CC_REGULATED, CC_NPOS, CC_NVEL, CC_NSIG = range(6)
CC_REF, CC_INV, CC_GAINS, CC_NGAINS = range(6, 10)
CC_HEADER = 10
#: Length of the state block.
CS_SIZE = AS_SIZE
# -- output block ---------------------------------------------------------------------------
O_VOLTAGE, O_EFFORT, O_REFERENCE, O_REFERENCE_VELOCITY, O_ERROR = range(5)
OUT_HEADER = 5
#: Status bits of :func:`control_step`.
STATUS_OK = 0
STATUS_EFFORT = 1
STATUS_STATE = 2
STATUS_LAYOUT = 4


@kernel
def layout_ok(cc: np.ndarray, cs: np.ndarray, position: np.ndarray, velocity: np.ndarray,
              out: np.ndarray) -> bool:
    """Whether the ids are known and every array is as long as the layout needs."""
    if cc.shape[0] < CC_HEADER or cs.shape[0] < CS_SIZE:
        return False
    ctrl = int(cc[CC_CONTROLLER])
    inv = int(cc[CC_INVERSE])
    lo, hi = LAW_IDS
    if ctrl < lo or ctrl > hi or inv < 0 or inv > SMOOTH:
        return False
    return (position.shape[0] >= int(cc[CC_NPOS]) and velocity.shape[0] >= int(cc[CC_NVEL])
            and out.shape[0] >= OUT_HEADER + int(cc[CC_NSIG])
            and cc.shape[0] >= int(cc[CC_GAINS]) + int(cc[CC_NGAINS])
            and cc.shape[0] >= int(cc[CC_INV]) + I_SIZE)


@kernel
def control_reset(cc: np.ndarray, cs: np.ndarray) -> None:
    """The state back to its initial values: ``theta_hat = theta_0``, ``lambda_hat = lambda_0``
    for ARC/AFRC, zeros for the stateless laws."""
    ctrl = int(cc[CC_CONTROLLER])
    if ctrl == ARC or ctrl == AFRC:
        o = int(cc[CC_GAINS])
        adaptive_reset(cc[o:o + int(cc[CC_NGAINS])], cs)
    else:
        cs[:] = 0.0


@inline_kernel
def control_step(cc: np.ndarray, cs: np.ndarray, t: float, position: np.ndarray,
                 velocity: np.ndarray, dt: float, out: np.ndarray) -> int:
    """One sample of the control law (see the module docstring for the blocks).

    Args:
        cc, cs: Constants and state (``cs`` is mutated by the adaptive laws).
        t: Sample time of the measurement (s).
        position, velocity: Measured joint positions and velocities (C-contiguous float64,
            like the blocks: another layout compiles another specialization).
        dt: Sample period (s).
        out: Receives voltage, effort, reference, reference velocity, error and the signals.

    Returns:
        The status bits (:data:`STATUS_OK` = 0 when all is finite).
    """
    if not layout_ok(cc, cs, position, velocity, out):
        return STATUS_LAYOUT
    return control_sample(cc, cs, t, position, velocity, dt, out)


@inline_kernel
def builtin_effort(cc: np.ndarray, g: np.ndarray, cs: np.ndarray, t: float,
                   position: np.ndarray, velocity: np.ndarray, x_d: float, xd_dot: float,
                   xd_ddot: float, dt: float, sig: np.ndarray) -> tuple[float, int]:
    """The effort ``u`` (N m or N) of the built-in law ``cc[CC_CONTROLLER]`` on its gains
    block ``g``, its signals written to ``sig``, and :data:`STATUS_STATE` when an adaptive
    estimate is not finite (else :data:`STATUS_OK`): the :data:`law_effort` of the built-in
    laws."""
    ctrl = int(cc[CC_CONTROLLER])
    status = STATUS_OK
    if ctrl == PD_GRAVITY or ctrl == PDDZ:
        u = pd_step(g, position, velocity, x_d, xd_dot, sig)
    elif ctrl == BACKSTEPPING:
        u = backstepping_step(g, position, x_d, sig)
    else:
        j = int(g[A_JOINT])
        u = adaptive_step(g, cs, position[j], velocity[j], x_d, xd_dot, xd_ddot, dt, sig)
        for i in range(3):
            if not math.isfinite(cs[AS_THETA + i]):
                status |= STATUS_STATE
        if not math.isfinite(cs[AS_LAMBDA]):
            status |= STATUS_STATE
    return u, status


#: The law :func:`control_sample` calls and the controller ids :func:`layout_ok` accepts: the
#: built-in ones here; :func:`dz_control.kernels.compiled.compile_law` compiles copies of
#: these kernels with a plug-in's law bound instead (the one reference, inverse and loop).
law_effort = builtin_effort
LAW_IDS = (PD_GRAVITY, AFRC)


@inline_kernel
def control_sample(cc: np.ndarray, cs: np.ndarray, t: float, position: np.ndarray,
                   velocity: np.ndarray, dt: float, out: np.ndarray) -> int:
    """:func:`control_step` on blocks already checked by :func:`layout_ok`: the compiled loop
    checks once per run, not per sample (the check is a call with five arrays; its share was
    not measured alone: the layout check and the plant's scalar path together took the closed
    loop from 980 to 830 ns per sample)."""
    o = int(cc[CC_REF])
    x_d, xd_dot, xd_ddot = reference_sample(cc[o:], t)
    o = int(cc[CC_GAINS])
    u, status = law_effort(cc, cc[o:o + int(cc[CC_NGAINS])], cs, t, position, velocity, x_d,
                           xd_dot, xd_ddot, dt, out[OUT_HEADER:])
    o = int(cc[CC_INV])
    v = apply_inverse_block(int(cc[CC_INVERSE]), u, cc[o:o + I_SIZE])
    if not (math.isfinite(u) and math.isfinite(v)):
        status |= STATUS_EFFORT
    out[O_VOLTAGE] = v
    out[O_EFFORT] = u
    out[O_REFERENCE] = x_d
    out[O_REFERENCE_VELOCITY] = xd_dot
    out[O_ERROR] = position[int(cc[CC_REGULATED])] - x_d
    return status
