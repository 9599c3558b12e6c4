"""Paper 000 comparison, PD with gravity compensation vs PDDZ, on both pendulums, offline.

Usage::

    .venv/bin/python scripts/pendulum_compare.py [--scenario cart_pendulum furuta]
        [--duration 10] [--set gains.k_sign=0.0 ...]

PD = ``pd_gravity`` + ``inverse: none`` with ``K_p = 400``, ``K_d = 20``; PDDZ = the scenario's
``controller:`` section (``pddz`` + ``nonsmooth``, ``K_p = 200``, ``K_d = 20``, ``K = 0.01``).
``--set`` overrides PDDZ controller parameters. Metrics (eq. 27, rectangle rule on the sample
grid): RMSE of the angle error ``e12`` (rad), of the desired effort ``u_pd`` and of the effort
the actuator delivered ``DZ(v)`` (N or N m; the torque sensor's reading without its noise is not
logged, so the column is ``DZ`` of the applied voltage), the RMSE of ``e12`` over the last
second (the dead-zone regime near the upright equilibrium) and the cart/arm travel ``x11(T)``.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dz_control.metrics import rmse  # noqa: E402
from dz_control.scenario import Trace, load_scenario, simulate  # noqa: E402
from dz_plant.deadzone import DeadZone  # noqa: E402

#: The paper's baseline, section 5: PD with gravity compensation of Lewis et al., no inverse.
PD_OVERRIDES = {'controller': 'pd_gravity', 'inverse': 'none', 'gains.k_p': 400.0,
                'gains.k_d': 20.0}


def metrics(trace: Trace, deadzone: DeadZone) -> dict[str, float]:
    """Figures of one run (see the module docstring)."""
    dt = float(trace.t[1] - trace.t[0])
    last = int(round(1.0 / dt))
    return {
        'rmse_e12': rmse(trace.error),
        'rmse_u': rmse(trace.effort),
        'rmse_dz': rmse(deadzone(trace.applied_voltage)),
        'rmse_e12_last_1s': rmse(trace.error[-last:]),
        'max_abs_e12': float(np.max(np.abs(trace.error))),
        'min_e12': float(np.min(trace.error)),
        'x11_end': float(trace.true_state[-1, 0]),
    }


def main(argv: list[str] | None = None) -> int:
    """Run PD and PDDZ on each scenario and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--scenario', nargs='+', default=['cart_pendulum', 'furuta'])
    ap.add_argument('--duration', type=float, default=None, help='sim time (s); run.duration_s')
    ap.add_argument('--set', action='append', default=[], metavar='PARAM=VALUE',
                    help='override a PDDZ controller parameter')
    args = ap.parse_args(argv)
    header = (f'{"scenario":14s} {"ctrl":5s} {"RMSE e12 rad":>12s} {"RMSE u":>8s} '
              f'{"RMSE DZ(v)":>10s} {"RMSE e12 last1s":>15s} {"min e12":>8s} {"x11(T)":>7s} '
              f'{"wall s":>6s}')
    print(header)
    for name in args.scenario:
        sections = load_scenario(name)
        plant = sections['plant']
        duration = args.duration or float(sections.get('run', {}).get('duration_s', 10.0))
        pddz = dict(sections['controller'])
        for item in args.set:
            key, _, raw = item.partition('=')
            pddz[key] = yaml.safe_load(raw)
        pd = {k: v for k, v in pddz.items() if not k.startswith('gains.')} | PD_OVERRIDES
        deadzone = DeadZone(**{k[9:]: v for k, v in plant.items() if k.startswith('deadzone.')})
        for label, ctrl in (('PD', pd), ('PDDZ', pddz)):
            t0 = time.perf_counter()
            m = metrics(simulate(plant, ctrl, duration), deadzone)
            wall = time.perf_counter() - t0
            print(f'{name:14s} {label:5s} {m["rmse_e12"]:12.4e} {m["rmse_u"]:8.4f} '
                  f'{m["rmse_dz"]:10.4f} {m["rmse_e12_last_1s"]:15.3e} {m["min_e12"]:8.4f} '
                  f'{m["x11_end"]:7.2f} {wall:6.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
