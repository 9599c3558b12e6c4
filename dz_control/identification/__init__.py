"""Dead-zone identification from a blocked-rotor torque sweep (paper 002 section 4.2, SPEC 2).

With the rotor blocked and the amplifier in current mode the torque sensor reads
``T = DZ(V) + noise``. The commissioning procedure has three pure steps, all here:

1. :func:`design_sweep`: a staircase of amplifier voltages, up and down (so a hysteresis or
   drift shows up as a misfit instead of biasing one breakpoint), repeated to average noise.
   Each step is held ``settle_s + hold_s``; the first ``settle_s`` are discarded.
2. :func:`reduce_sweep`: cuts the recorded samples into steps (runs of equal commands), drops
   the settle part and averages the rest, one ``(V, mean T, n)`` point per step.
3. :func:`fit_deadzone`: least squares of ``DZ(V; m_p, b_p, m_n, b_n)`` with the breakpoints
   estimated by the fit, robust to outliers, with 95 % confidence intervals (the method
   decisions are in :mod:`dz_control.identification.fit`).

Modules, one concern each:

* :mod:`~dz_control.identification.schedule`: the sweep staircase (:class:`SweepSchedule`,
  :func:`design_sweep`);
* :mod:`~dz_control.identification.config`: the node's parameter schema and its validation
  (:func:`identify_defaults`, :class:`IdentifyConfig`, :func:`identify_config`);
* :mod:`~dz_control.identification.record`: recorded samples and their reduction
  (:class:`SweepRecord`, :class:`ReducedSweep`, :func:`reduce_sweep`,
  :func:`run_sweep_offline`);
* :mod:`~dz_control.identification.result`: the fit result (:class:`DeadZoneFit`,
  :data:`PARAMETER_NAMES`);
* :mod:`~dz_control.identification.fit`: the fit (:func:`fit_deadzone`, :func:`identify`);
* :mod:`~dz_control.identification.paramfile`: the controller parameter file
  (:func:`write_parameter_file`);
* :mod:`~dz_control.identification.bagfile`: reading a recorded sweep (:func:`read_sweep_bag`);
* :mod:`~dz_control.identification.frombag`: the offline ``dz-identify --from-bag`` path
  (:func:`identify_from_bag`).

No rclpy here: the node (:mod:`dz_control.ros.identify_node`), the offline bag path and the tests
all call these functions.
"""
from __future__ import annotations

import importlib
from typing import Any

# Names are loaded on first use (PEP 562): the fit needs scipy, 1.1 s of imports, and every
# scenario load reads this package's parameter schema (identify.* keys); importing the fit
# with it made a process's first closed-loop sample 2.0 s instead of under 1 s (measured,
# dz-bench startup.node_warm_s).
_WHERE = {
    'read_sweep_bag': 'bagfile', 'DEFAULT_STEP_V': 'config', 'IdentifyConfig': 'config',
    'identify_config': 'config', 'identify_defaults': 'config', 'fit_deadzone': 'fit',
    'identify': 'fit', 'BagIdentification': 'frombag', 'identify_from_bag': 'frombag',
    'write_parameter_file': 'paramfile', 'ReducedSweep': 'record', 'SweepRecord': 'record',
    'reduce_sweep': 'record', 'run_sweep_offline': 'record', 'PARAMETER_NAMES': 'result',
    'DeadZoneFit': 'result', 'SweepSchedule': 'schedule', 'design_sweep': 'schedule',
}

__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(importlib.import_module(f'{__name__}.{_WHERE[name]}'), name)
    globals()[name] = value
    return value
