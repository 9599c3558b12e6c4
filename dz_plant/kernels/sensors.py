"""Sensor kernels: the saturating, quantizing DAC and the encoder quantizer."""
from __future__ import annotations

import numpy as np

from dz_plant.kernels.jit import inline_kernel, kernel

__all__ = ['SENSOR_SIZE', 'dac_convert', 'dac_convert_rows', 'quantize']

#: Layout of a DAC block: v_min, v_max, lsb (0 = ideal), v_top (the highest output), the
#: highest code ``2**bits - 1`` (V, V, V, V, 1).
SENSOR_SIZE = 5


@inline_kernel
def quantize(x: float, quantum: float) -> float:
    """``x`` rounded (half to even) to the nearest multiple of ``quantum``; 0 passes ``x``."""
    if quantum > 0.0:
        return np.rint(x / quantum) * quantum
    return x


@inline_kernel
def dac_convert(v: float, dac: np.ndarray) -> tuple[float, bool]:
    """The DAC output (V) for the command ``v`` (V), and whether it saturated.

    The command is clipped before it is coded, so that a huge finite command saturates instead
    of overflowing the code computation.
    """
    v_min, v_max, lsb, v_top, top_code = dac[0], dac[1], dac[2], dac[3], dac[4]
    if lsb > 0.0:
        span = min(max(v, v_min - lsb), v_max + lsb) - v_min
        code = np.rint(span / lsb)
        out = v_min + min(max(code, 0.0), top_code) * lsb
    else:
        out = min(max(v, v_min), v_max)
    return out, (v < v_min) or (v > v_top)


@kernel
def dac_convert_rows(v: np.ndarray, dac: np.ndarray, out: np.ndarray,
                     saturated: np.ndarray) -> None:
    """:func:`dac_convert` elementwise over a flat array."""
    for i in range(v.shape[0]):
        out[i], saturated[i] = dac_convert(v[i], dac)
