"""dz_control: inverse dead-zones, controllers, identification, analysis and the run tools.

The core modules (:mod:`dz_control.inverse`, :mod:`dz_control.controllers`,
:mod:`dz_control.reference`, :mod:`dz_control.config`, :mod:`dz_control.scenario`) have no rclpy
import; the ``*_node`` modules and the run tool wrap them in ROS 2.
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
