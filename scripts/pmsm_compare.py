"""Paper 002 comparison C1-C4 on the PMSM scenario, offline (no ROS); prints a table.

Usage::

    .venv/bin/python scripts/pmsm_compare.py [--scenario pmsm] [--duration 10]
        [--set gains.eps=4.0 ...]

C1 = afrc + none, C2 = afrc + nonsmooth, C3 = arc + smooth, C4 = afrc + smooth; every other
controller parameter comes from the scenario's ``controller:`` section (``--set`` overrides).

Metrics, over the whole run (sample period ``dt``):

* tracking RMSE and max |e| (rad) of ``e = x1_measured - x_d``;
* control RMSE: RMS of the command voltage (V) and of the effort ``u`` (N m);
* TV: total variation of the command, ``sum |V_k - V_{k-1}|`` (V);
* chattering index: sign changes of the increments ``dV_k`` per second (1/s); a smooth command
  changes direction a few times per period of the reference, a chattering one every few samples;
* jumps: samples with ``|dV| > 50 mV``, a third of the non-smooth inverse's band jump
  ``b_p - b_n = 0.145 V`` (the index above also counts encoder-quantization jitter of a few mV).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dz_control.scenario import Trace, load_scenario, simulate  # noqa: E402

CASES = {
    'C1': ('afrc', 'none'),
    'C2': ('afrc', 'nonsmooth'),
    'C3': ('arc', 'smooth'),
    'C4': ('afrc', 'smooth'),
}


def metrics(trace: Trace) -> dict[str, float]:
    """The comparison figures of one run (see the module docstring)."""
    e = trace.error
    v = trace.voltage
    dv = np.diff(v)
    signs = np.sign(dv[dv != 0.0])
    duration = len(v) * (trace.t[1] - trace.t[0])
    return {
        'rmse_rad': float(np.sqrt(np.mean(e ** 2))),
        'max_err_rad': float(np.max(np.abs(e))),
        'rms_v': float(np.sqrt(np.mean(v ** 2))),
        'rms_u': float(np.sqrt(np.mean(trace.effort ** 2))),
        'tv_v': float(np.sum(np.abs(dv))),
        'chatter_per_s': float(np.count_nonzero(np.diff(signs)) / duration),
        'jumps': int(np.count_nonzero(np.abs(dv) > 0.05)),
    }


def main(argv: list[str] | None = None) -> int:
    """Run the four cases and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--scenario', default='pmsm')
    ap.add_argument('--duration', type=float, default=None, help='sim time (s); run.duration_s')
    ap.add_argument('--cases', default='C1,C2,C3,C4')
    ap.add_argument('--set', action='append', default=[], metavar='NAME=YAML',
                    help='override a controller parameter')
    args = ap.parse_args(argv)
    scenario = load_scenario(args.scenario)
    duration = args.duration or float(scenario.get('run', {}).get('duration_s', 10.0))
    base = dict(scenario['controller'])
    for item in args.set:
        key, _, value = item.partition('=')
        base[key] = yaml.safe_load(value)
    print(f'scenario {args.scenario}, {duration:g} s')
    print(f'{"case":4} {"law":15} {"RMSE e (rad)":>12} {"max|e| (rad)":>12} {"RMS V (V)":>10} '
          f'{"RMS u (Nm)":>10} {"TV V (V)":>10} {"chatter (1/s)":>13} {"jumps":>6} {"wall (s)":>8}')
    for case in args.cases.split(','):
        controller, inverse = CASES[case]
        params = dict(base, controller=controller, inverse=inverse)
        t0 = time.perf_counter()
        trace = simulate(scenario['plant'], params, duration)
        wall = time.perf_counter() - t0
        m = metrics(trace)
        print(f'{case:4} {controller + "+" + inverse:15} {m["rmse_rad"]:12.3e} '
              f'{m["max_err_rad"]:12.3e} {m["rms_v"]:10.4f} {m["rms_u"]:10.4f} '
              f'{m["tv_v"]:10.2f} {m["chatter_per_s"]:13.1f} {m["jumps"]:6d} {wall:8.1f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
