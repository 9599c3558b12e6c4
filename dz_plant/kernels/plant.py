"""The plant's sample kernel: DAC, dead-zone, RK4 (with the delay history), lock, sensors.

One call of :func:`plant_step` is one sample of :class:`~dz_plant.simulator.PlantSimulator`: the
command (V) goes through the DAC, is held over ``[t_k, t_{k+1})``, drives the model through the
dead-zone (``DZ(V, t)`` at every RK4 stage time), then the encoder quantizes the new positions
and differentiates them backwards. The torque sensor's noise-free reading is kept; the noise is
drawn by the caller (NumPy's generator, so a run's noise does not depend on who drives it).

Three arrays carry everything (each array argument costs about 0.2 us from Python; measured):

* ``c`` (constants), float64: a header of :data:`C_HEADER` entries (offsets ``C_*``), then the
  dead-zone block, DAC block, encoder quanta, joint position indices, lock mask, initial state
  and model parameters, at the offsets the header gives;
* ``s`` (state), float64: ``S_*`` scalars, then ``x``, the last quantized positions and the
  differenced velocities;
* ``buf``, float64 ``(2 cap + 8, n_states)``: the history ring (``x`` rows, then ``x'`` rows),
  then work rows for the RK4 slopes.
"""
from __future__ import annotations

import numpy as np

from dz_plant.kernels.deadzone import deadzone_at
from dz_plant.kernels.dynamics import dynamics
from dz_plant.kernels.integrator import history_push, history_read, rk4_combine, rk4_stage
from dz_plant.kernels.jit import inline_kernel, kernel
from dz_plant.kernels.sensors import dac_convert, quantize

__all__ = ['C_HEADER', 'S_HEADER', 'STATUS_HISTORY', 'STATUS_OK', 'plant_reset', 'plant_step']

# -- constants header -----------------------------------------------------------------------
C_MODEL, C_NX, C_NJ, C_ACT, C_DT, C_SUBSTEPS, C_HISTORY, C_TAU, C_CAP = range(9)
C_DZ, C_DAC, C_QUANTUM, C_POSIDX, C_LOCK, C_X0, C_PARAMS, C_NPARAMS = range(9, 17)
C_HEADER = 17
# -- state header ---------------------------------------------------------------------------
S_STEP, S_VOLTAGE, S_SATURATED, S_EFFORT, S_LOCKED, S_ENABLED, S_COUNT, S_STATUS = range(8)
S_HEADER = 8
#: Step status: ok, or the delay history no longer held a sample it needed.
STATUS_OK = 0
STATUS_HISTORY = 1
# -- work rows after the ring ---------------------------------------------------------------
W_K1, W_K2, W_K3, W_K4, W_Y, W_XD, W_XNEW, W_DX = range(8)


@inline_kernel
def _rhs(model: int, t: float, y: np.ndarray, u: float, p: np.ndarray, history: bool,
         c: np.ndarray, s: np.ndarray, buf: np.ndarray, xd: np.ndarray,
         out: np.ndarray) -> None:
    """``out = f(t, y)`` with effort ``u`` and, for delay models, ``x(t - tau)`` from the ring."""
    if history:
        nx = int(c[C_NX])
        cap = int(c[C_CAP])
        o = int(c[C_X0])
        if not history_read(t, c[C_TAU], c[C_DT] / c[C_SUBSTEPS], 0.0, c[o:o + nx],
                            buf[:cap], buf[cap:2 * cap], int(s[S_COUNT]), xd):
            s[S_STATUS] = STATUS_HISTORY
    dynamics(model, t, y, u, xd, p, out)


@kernel
def _measure_positions(c: np.ndarray, s: np.ndarray) -> None:
    """Quantize the joint positions of ``x`` into the last-positions slot (no velocity)."""
    nx, nj = int(c[C_NX]), int(c[C_NJ])
    oq, oi = int(c[C_QUANTUM]), int(c[C_POSIDX])
    for j in range(nj):
        s[S_HEADER + nx + j] = quantize(s[S_HEADER + int(c[oi + j])], c[oq + j])


@kernel
def plant_reset(c: np.ndarray, s: np.ndarray, buf: np.ndarray) -> None:
    """Back to the initial state at ``t = 0``: held command 0 V, history restarted."""
    nx, nj = int(c[C_NX]), int(c[C_NJ])
    s[S_STEP] = 0.0
    s[S_VOLTAGE] = 0.0
    s[S_SATURATED] = 0.0
    s[S_EFFORT] = 0.0
    s[S_ENABLED] = 1.0
    s[S_COUNT] = 0.0
    s[S_STATUS] = STATUS_OK
    o = int(c[C_X0])
    x = s[S_HEADER:S_HEADER + nx]
    x[:] = c[o:o + nx]
    _measure_positions(c, s)
    s[S_HEADER + nx + nj:S_HEADER + nx + 2 * nj] = 0.0
    if c[C_HISTORY] != 0.0:
        cap = int(c[C_CAP])
        w = buf.shape[0] - 8
        op = int(c[C_PARAMS])
        _rhs(int(c[C_MODEL]), 0.0, x, 0.0, c[op:op + int(c[C_NPARAMS])], True, c, s, buf,
             buf[w + W_XD], buf[w + W_DX])
        s[S_COUNT] = history_push(buf[:cap], buf[cap:2 * cap], 0, x, buf[w + W_DX])


@inline_kernel
def plant_step(c: np.ndarray, s: np.ndarray, buf: np.ndarray, command_v: float,
               enabled: bool) -> int:
    """Apply ``command_v`` (V) over one period and advance to the next sample.

    Args:
        c, s, buf: The plant's constants, state and buffers (see the module docstring).
        command_v: Amplifier input (V), finite.
        enabled: ``False`` is torque-off: the amplifier output is 0 whatever the command.

    Returns:
        :data:`STATUS_OK`, or :data:`STATUS_HISTORY` when the delay history was too short.
    """
    nx, nj = int(c[C_NX]), int(c[C_NJ])
    model = int(c[C_MODEL])
    odac, odz, op = int(c[C_DAC]), int(c[C_DZ]), int(c[C_PARAMS])
    dz = c[odz:odz + 11]
    p = c[op:op + int(c[C_NPARAMS])]
    v_out, saturated = dac_convert(command_v, c[odac:odac + 5])
    voltage = v_out if enabled else 0.0
    s[S_VOLTAGE] = voltage
    s[S_SATURATED] = 1.0 if (saturated and enabled) else 0.0
    s[S_ENABLED] = 1.0 if enabled else 0.0
    dt = c[C_DT]
    substeps = int(c[C_SUBSTEPS])
    t0 = s[S_STEP] * dt
    h = dt / substeps
    x = s[S_HEADER:S_HEADER + nx]
    w = buf.shape[0] - 8
    k1, k2, k3, k4 = buf[w + W_K1], buf[w + W_K2], buf[w + W_K3], buf[w + W_K4]
    y, x_new, dx, xd = buf[w + W_Y], buf[w + W_XNEW], buf[w + W_DX], buf[w + W_XD]
    history = c[C_HISTORY] != 0.0
    varying = history or dz[10] != 0.0
    locked = s[S_LOCKED] != 0.0
    lock = int(c[C_LOCK])
    for i in range(substeps):
        t = t0 + i * h
        half = t + 0.5 * h
        # A constant dead-zone under a held command gives a constant torque over the step.
        u1 = deadzone_at(voltage, t, dz) if enabled else 0.0
        u2 = u1
        u4 = u1
        if varying and enabled:
            u2 = deadzone_at(voltage, half, dz)
            u4 = deadzone_at(voltage, t + h, dz)
        _rhs(model, t, x, u1, p, history, c, s, buf, xd, k1)
        rk4_stage(x, 0.5 * h, k1, y)
        _rhs(model, half, y, u2, p, history, c, s, buf, xd, k2)
        rk4_stage(x, 0.5 * h, k2, y)
        _rhs(model, half, y, u2, p, history, c, s, buf, xd, k3)
        rk4_stage(x, h, k3, y)
        _rhs(model, t + h, y, u4, p, history, c, s, buf, xd, k4)
        rk4_combine(x, h, k1, k2, k3, k4, x_new)
        if locked:
            for j in range(nx):
                if c[lock + j] == 0.0:
                    x[j] = x_new[j]
        else:
            x[:] = x_new
        if history:
            cap = int(c[C_CAP])
            _rhs(model, t + h, x, u4, p, True, c, s, buf, xd, dx)
            s[S_COUNT] = history_push(buf[:cap], buf[cap:2 * cap], int(s[S_COUNT]), x, dx)
    s[S_STEP] += 1.0
    s[S_EFFORT] = deadzone_at(voltage, s[S_STEP] * dt, dz) if enabled else 0.0
    prev = S_HEADER + nx
    vel = prev + nj
    oq, oi = int(c[C_QUANTUM]), int(c[C_POSIDX])
    for j in range(nj):
        position = quantize(x[int(c[oi + j])], c[oq + j])
        s[vel + j] = (position - s[prev + j]) / dt
        s[prev + j] = position
    return int(s[S_STATUS])
