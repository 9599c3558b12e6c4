"""dz_control: inverse dead-zones, controllers, identification, analysis and the run tools.

Layers, each importing only from the ones before it:

* the core (this package outside ``ros/`` and ``tools/``: inverses, controllers, reference,
  configuration, scenarios and the offline loop, batch engine and sweeps, metrics, analysis,
  identification, bags, file output) imports no rclpy;
* :mod:`dz_control.ros`: the nodes (controller, identification, recorder, fault injector), the
  direct-take spinner, node composition for ``dz-run``, replay;
* :mod:`dz_control.tools`: the command-line tools.
"""
from __future__ import annotations

from dz_control.config import ControlLaw, ControlOutput, build_control_law, controller_defaults
from dz_control.controllers import CONTROLLER_NAMES, Controller, MeasuredState, controller_class
from dz_control.errors import DzControlError, IdentificationError, RunError
from dz_control.inverse import (INVERSE_KINDS, DeadZoneEstimate, apply_inverse,
                                nonsmooth_inverse, smooth_inverse)
from dz_control.reference import MultiSine, ReferenceSample, SetPoint

__all__ = [
    'CONTROLLER_NAMES', 'INVERSE_KINDS', 'ControlLaw', 'ControlOutput', 'Controller',
    'DeadZoneEstimate', 'DzControlError', 'IdentificationError', 'MeasuredState', 'MultiSine',
    'ReferenceSample', 'RunError', 'SetPoint', 'apply_inverse', 'build_control_law',
    'controller_class', 'controller_defaults', 'nonsmooth_inverse', 'smooth_inverse',
]
