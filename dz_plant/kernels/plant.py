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
from dz_plant.kernels.dynamics import FAST_STATES, derivative, dynamics
from dz_plant.kernels.integrator import (history_push, history_read, rk4_combine, rk4_next,
                                         rk4_point, rk4_stage)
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
def _read_delayed(t: float, c: np.ndarray, s: np.ndarray, buf: np.ndarray,
                  xd: np.ndarray) -> None:
    """``xd = x(t - tau)`` from the ring; a sample no longer held sets the history status."""
    nx = int(c[C_NX])
    cap = int(c[C_CAP])
    o = int(c[C_X0])
    if not history_read(t, c[C_TAU], c[C_DT] / c[C_SUBSTEPS], 0.0, c[o:o + nx],
                        buf[:cap], buf[cap:2 * cap], int(s[S_COUNT]), xd):
        s[S_STATUS] = STATUS_HISTORY


@inline_kernel
def _rhs(model: int, t: float, y: np.ndarray, u: float, p: np.ndarray, history: bool,
         c: np.ndarray, s: np.ndarray, buf: np.ndarray, xd: np.ndarray,
         out: np.ndarray) -> None:
    """``out = f(t, y)`` with effort ``u`` and, for delay models, ``x(t - tau)`` from the ring."""
    if history:
        _read_delayed(t, c, s, buf, xd)
    dynamics(model, t, y, u, xd, p, out)


@inline_kernel
def _slopes(model: int, t: float, x: tuple[float, float, float, float], u: float,
            p: np.ndarray, history: bool, c: np.ndarray, s: np.ndarray, buf: np.ndarray,
            xd: np.ndarray) -> tuple[float, float, float, float]:
    """:func:`_rhs` on the state held as four scalars (:func:`~dz_plant.kernels.dynamics.
    derivative`)."""
    if history:
        _read_delayed(t, c, s, buf, xd)
    return derivative(model, t, x[0], x[1], x[2], x[3], u, xd, p)


@inline_kernel
def _point4(x: tuple[float, float, float, float], c: float,
            k: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    return (rk4_point(x[0], c, k[0]), rk4_point(x[1], c, k[1]), rk4_point(x[2], c, k[2]),
            rk4_point(x[3], c, k[3]))


@inline_kernel
def _next4(x: tuple[float, float, float, float], h: float, k1: tuple[float, float, float, float],
           k2: tuple[float, float, float, float], k3: tuple[float, float, float, float],
           k4: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    return (rk4_next(x[0], h, k1[0], k2[0], k3[0], k4[0]),
            rk4_next(x[1], h, k1[1], k2[1], k3[1], k4[1]),
            rk4_next(x[2], h, k1[2], k2[2], k3[2], k4[2]),
            rk4_next(x[3], h, k1[3], k2[3], k3[3], k4[3]))


@inline_kernel
def _stage_inputs(voltage: float, t: float, half: float, h: float, dz: np.ndarray,
                  varying: bool, u_held: float) -> tuple[float, float, float]:
    """The amplifier output at one RK4 substep's stage times ``t``, ``t + h/2``, ``t + h``:
    the time-varying dead-zone evaluated at each, or ``u_held`` (a constant dead-zone, once
    per sample, or the drive disabled)."""
    if varying:
        return (deadzone_at(voltage, t, dz), deadzone_at(voltage, half, dz),
                deadzone_at(voltage, t + h, dz))
    return u_held, u_held, u_held


@inline_kernel
def _held(x: float, x_new: float, j: int, nx: int, locked: bool, c: np.ndarray,
          lock: int) -> float:
    """Component ``j`` after a substep: frozen while locked where the lock mask says so."""
    if j < nx and locked and c[lock + j] != 0.0:
        return x
    return x_new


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
    history = c[C_HISTORY] != 0.0
    varying = history or dz[10] != 0.0
    # A constant dead-zone under a held command gives one torque over the whole sample: one
    # evaluation serves every RK4 stage and the torque sensor.
    u_held = deadzone_at(voltage, t0, dz) if enabled else 0.0
    # The PMSM (the hot model: the rig, the batch studies) gets its own inlined copy of the
    # substeps with its id and "no history" as constants, so the dispatch folds away; the
    # other models share one called copy. Measured: the PMSM plant step in a compiled loop
    # 599 -> 433 ns per sample, the closed loop 830 -> 585 ns. A second inlined copy (for
    # the others) made the warm-up compile 312 s instead of 62 s; one for each model, >10 min.
    if model == 0 and not history:
        _advance_scalars(0, c, s, buf, voltage, enabled, dz, p, t0, h, substeps, False,
                         varying, u_held)
    elif model >= 0 and nx <= FAST_STATES:
        _advance_called(model, c, s, buf, voltage, enabled, dz, p, t0, h, substeps, history,
                        varying, u_held)
    else:
        _advance_rows(model, c, s, buf, voltage, enabled, dz, p, t0, h, substeps, history,
                      varying, u_held)
    s[S_STEP] += 1.0
    if varying and enabled:
        s[S_EFFORT] = deadzone_at(voltage, s[S_STEP] * dt, dz)
    else:
        s[S_EFFORT] = u_held
    prev = S_HEADER + nx
    vel = prev + nj
    oq, oi = int(c[C_QUANTUM]), int(c[C_POSIDX])
    for j in range(nj):
        position = quantize(s[S_HEADER + int(c[oi + j])], c[oq + j])
        s[vel + j] = (position - s[prev + j]) / dt
        s[prev + j] = position
    return int(s[S_STATUS])


@inline_kernel
def _advance_scalars(model: int, c: np.ndarray, s: np.ndarray, buf: np.ndarray,
                     voltage: float, enabled: bool, dz: np.ndarray, p: np.ndarray, t0: float,
                     h: float, substeps: int, history: bool, varying: bool,
                     u_held: float) -> None:
    """The substeps of a built-in model with the state in locals (four scalars, see
    :func:`~dz_plant.kernels.dynamics.derivative`), written back to ``s`` once per sample
    (and before each history push). The same equations as :func:`_advance_rows` in the same
    order, so the results are bitwise those of the array form. Why: read and written through
    the work rows, the PMSM plant step cost 725-930 ns in the compiled loop; a scalar
    prototype 318 ns (this machine)."""
    nx = int(c[C_NX])
    lock = int(c[C_LOCK])
    locked = s[S_LOCKED] != 0.0
    xs = s[S_HEADER:S_HEADER + nx]
    x = (xs[0], xs[1] if nx > 1 else 0.0, xs[2] if nx > 2 else 0.0, xs[3] if nx > 3 else 0.0)
    w = buf.shape[0] - 8
    xd = buf[w + W_XD]
    for i in range(substeps):
        t = t0 + i * h
        half = t + 0.5 * h
        u1, u2, u4 = _stage_inputs(voltage, t, half, h, dz, varying and enabled, u_held)
        k1 = _slopes(model, t, x, u1, p, history, c, s, buf, xd)
        k2 = _slopes(model, half, _point4(x, 0.5 * h, k1), u2, p, history, c, s, buf, xd)
        k3 = _slopes(model, half, _point4(x, 0.5 * h, k2), u2, p, history, c, s, buf, xd)
        k4 = _slopes(model, t + h, _point4(x, h, k3), u4, p, history, c, s, buf, xd)
        x_new = _next4(x, h, k1, k2, k3, k4)
        x = (_held(x[0], x_new[0], 0, nx, locked, c, lock),
             _held(x[1], x_new[1], 1, nx, locked, c, lock),
             _held(x[2], x_new[2], 2, nx, locked, c, lock),
             _held(x[3], x_new[3], 3, nx, locked, c, lock))
        if history:
            for j in range(nx):
                xs[j] = x[j]
            dx = buf[w + W_DX]
            d = _slopes(model, t + h, x, u4, p, True, c, s, buf, xd)
            for j in range(nx):
                dx[j] = d[j]
            cap = int(c[C_CAP])
            s[S_COUNT] = history_push(buf[:cap], buf[cap:2 * cap], int(s[S_COUNT]), xs, dx)
    for j in range(nx):
        xs[j] = x[j]


@kernel
def _advance_called(model: int, c: np.ndarray, s: np.ndarray, buf: np.ndarray,
                    voltage: float, enabled: bool, dz: np.ndarray, p: np.ndarray, t0: float,
                    h: float, substeps: int, history: bool, varying: bool,
                    u_held: float) -> None:
    """:func:`_advance_scalars` compiled once and called (see :func:`plant_step` for why)."""
    _advance_scalars(model, c, s, buf, voltage, enabled, dz, p, t0, h, substeps, history,
                     varying, u_held)


@kernel
def _advance_rows(model: int, c: np.ndarray, s: np.ndarray, buf: np.ndarray, voltage: float,
                  enabled: bool, dz: np.ndarray, p: np.ndarray, t0: float, h: float,
                  substeps: int, history: bool, varying: bool, u_held: float) -> None:
    """The substeps of any model (a Python model's included) on the state and work rows.

    Only Python models take this path (object mode dominates their cost), so it is called,
    not inlined: inlined beside :func:`_advance_scalars` it doubled the closed loop's compile.
    """
    nx = int(c[C_NX])
    x = s[S_HEADER:S_HEADER + nx]
    w = buf.shape[0] - 8
    k1, k2, k3, k4 = buf[w + W_K1], buf[w + W_K2], buf[w + W_K3], buf[w + W_K4]
    y, x_new, dx, xd = buf[w + W_Y], buf[w + W_XNEW], buf[w + W_DX], buf[w + W_XD]
    locked = s[S_LOCKED] != 0.0
    lock = int(c[C_LOCK])
    for i in range(substeps):
        t = t0 + i * h
        half = t + 0.5 * h
        u1, u2, u4 = _stage_inputs(voltage, t, half, h, dz, varying and enabled, u_held)
        _rhs(model, t, x, u1, p, history, c, s, buf, xd, k1)
        rk4_stage(x, 0.5 * h, k1, y)
        _rhs(model, half, y, u2, p, history, c, s, buf, xd, k2)
        rk4_stage(x, 0.5 * h, k2, y)
        _rhs(model, half, y, u2, p, history, c, s, buf, xd, k3)
        rk4_stage(x, h, k3, y)
        _rhs(model, t + h, y, u4, p, history, c, s, buf, xd, k4)
        rk4_combine(x, h, k1, k2, k3, k4, x_new)
        for j in range(nx):
            x[j] = _held(x[j], x_new[j], j, nx, locked, c, lock)
        if history:
            cap = int(c[C_CAP])
            _rhs(model, t + h, x, u4, p, True, c, s, buf, xd, dx)
            s[S_COUNT] = history_push(buf[:cap], buf[cap:2 * cap], int(s[S_COUNT]), x, dx)
