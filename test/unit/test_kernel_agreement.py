"""The compiled core reproduces the NumPy implementation it replaced, and reports bad input.

``test/data/golden_numpy_1s.npz`` holds 1 s of :func:`dz_control.simulate.simulate` of every
case, recorded with the NumPy implementation (its commit is stored in the file under
``commit``) before the kernels replaced it. The kernels must reproduce it:

* bitwise: every quantized signal (encoder positions, differenced velocities, DAC output), the
  tracking error (a quantized position minus the reference), hence the RMSE and max error;
  and, for every case but the PMSM, the whole trajectory (voltages, efforts, true states,
  the controller's signals);
* within :data:`ULP_REL` relative: the PMSM's unquantized signals. The old code called NumPy's
  SIMD ``exp``/``tanh``/``arctan`` (AVX-512 on this machine), which differ from glibc's by 1 ulp
  for some arguments (measured: exp ~5 %, tanh ~28 %, arctan ~0.15 %); the kernels call glibc.
  Those enter the PMSM's friction (plant) and the AFRC fuzzy basis and smooth inverse (law).
  The DAC's quantization absorbs the differences: the applied voltage stays bitwise equal.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dz_control.kernels import control as kc
from dz_control.packing import new_output, pack_control, reset_state
from dz_control.config import build_control_law
from dz_control.metrics import summarize
from dz_control.scenario import load_scenario, select_controller
from dz_control.simulate import simulate

GOLDEN = np.load(Path(__file__).resolve().parents[1] / 'data' / 'golden_numpy_1s.npz')
#: Relative bound where libm differs (a few ulp of the terms summed).
ULP_REL = 1e-15
CASES = {
    'pmsm_C1': ('pmsm', 'afrc', 'none'), 'pmsm_C2': ('pmsm', 'afrc', 'nonsmooth'),
    'pmsm_C3': ('pmsm', 'arc', 'smooth'), 'pmsm_C4': ('pmsm', 'afrc', 'smooth'),
    'cart_PD': ('cart_pendulum', 'pd_gravity', 'none'),
    'cart_PDDZ': ('cart_pendulum', 'pddz', 'nonsmooth'),
    'furuta_PD': ('furuta', 'pd_gravity', 'none'), 'furuta_PDDZ': ('furuta', 'pddz', 'nonsmooth'),
    'delay1': ('delay_example_1', None, None), 'delay2': ('delay_example_2', None, None),
}
QUANTIZED = ('position', 'velocity', 'applied_voltage', 'error')
UNQUANTIZED = ('voltage', 'effort', 'torque', 'true_state')


def _trace(case: str):
    scenario, controller, inverse = CASES[case]
    s = load_scenario(scenario)
    ctrl = dict(s['controller'])
    if controller:
        select_controller(ctrl, controller)
    if inverse:
        ctrl['inverse'] = inverse
    return simulate(s['plant'], ctrl, 1.0)


def _close(name: str, got: np.ndarray, want: np.ndarray) -> None:
    scale = np.maximum(np.abs(want), np.max(np.abs(want)) * 1e-3)
    rel = np.max(np.abs(got - want) / np.where(scale > 0, scale, 1.0)) if want.size else 0.0
    print(f'  {name}: bitwise {np.mean(got == want):.4f}, max rel {rel:.1e}')
    assert rel <= ULP_REL, name


@pytest.mark.parametrize('case', sorted(CASES))
def test_compiled_core_reproduces_the_numpy_implementation(case: str) -> None:
    trace = _trace(case)
    for key in QUANTIZED:
        np.testing.assert_array_equal(getattr(trace, key), GOLDEN[f'{case}/{key}'], err_msg=key)
    want = summarize(GOLDEN[f'{case}/error'], GOLDEN[f'{case}/effort'],
                     GOLDEN[f'{case}/voltage'], 5e-4)
    got = summarize(trace.error, trace.effort, trace.voltage, 5e-4)
    assert got['tracking_rmse'] == want['tracking_rmse']
    assert got['max_error'] == want['max_error']
    signals = {k: GOLDEN[k] for k in GOLDEN.files if k.startswith(f'{case}/signal/')}
    assert {k.rsplit('/', 1)[1] for k in signals} == set(trace.signals)
    series = {**{k: (getattr(trace, k), GOLDEN[f'{case}/{k}']) for k in UNQUANTIZED},
              **{k: (trace.signals[k.rsplit('/', 1)[1]], v) for k, v in signals.items()}}
    for key, (got_s, want_s) in series.items():
        if case.startswith('pmsm'):
            _close(key, got_s, want_s)
        else:
            np.testing.assert_array_equal(got_s, want_s, err_msg=key)


def test_status_codes_never_raise() -> None:
    """A non-finite measurement, a short array or an unknown id is a status, not an exception."""
    law, _ = build_control_law(load_scenario('pmsm')['controller'])
    cc, cs = pack_control(law)
    out = new_output(cc)
    pos, vel = np.zeros(1), np.zeros(1)
    assert kc.control_step(cc, cs, 0.0, pos, vel, 5e-4, out) == kc.STATUS_OK
    status = kc.control_step(cc, cs, 0.0, np.array([np.nan]), vel, 5e-4, out)
    assert status == kc.STATUS_EFFORT | kc.STATUS_STATE
    reset_state(cc, cs)
    assert list(cs[:4]) == [*law.controller.params.theta_0, law.controller.params.lambda_0]
    assert kc.control_step(cc, cs, 0.0, np.zeros(0), vel, 5e-4, out) == kc.STATUS_LAYOUT
    assert kc.control_step(cc, cs, 0.0, pos, vel, 5e-4, out[:3]) == kc.STATUS_LAYOUT
    bad = cc.copy()
    bad[kc.CC_CONTROLLER] = 99
    assert kc.control_step(bad, cs, 0.0, pos, vel, 5e-4, out) == kc.STATUS_LAYOUT
    bad = cc.copy()
    bad[kc.CC_INVERSE] = 3
    assert kc.control_step(bad, cs, 0.0, pos, vel, 5e-4, out) == kc.STATUS_LAYOUT
    # A non-finite effort of a stateless law: nonsmooth maps NaN to 0 V, the status says so.
    law, _ = build_control_law(load_scenario('delay_example_1')['controller'])
    cc, cs = pack_control(law)
    out = new_output(cc)
    status = kc.control_step(cc, cs, 0.0, np.array([np.nan, 0.0]), np.zeros(2), 5e-4, out)
    assert status == kc.STATUS_EFFORT and out[kc.O_VOLTAGE] == 0.0
