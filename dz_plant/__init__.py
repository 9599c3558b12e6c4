"""dz_plant: the servo-drive plant emulator.

The core (dead-zone, models, integrator, sensors, simulator, the drive's command gate and
watchdog, the parameter schema) imports no rclpy. The ROS 2 layer lives in :mod:`dz_plant.ros`:
the plant node, the QoS and stamp conventions, the drain helper and the parameter-schema node
base that every node of the package builds on.
"""
from __future__ import annotations

from dz_plant.deadzone import DeadZone, deadzone_output, from_paper001
from dz_plant.errors import CommandError, DzPlantError, ParameterError
from dz_plant.models import MODEL_NAMES, PlantModel, make_model, model_class
from dz_plant.sensors import Dac, SensorConfig, quantize
from dz_plant.simulator import Measurement, PlantSimulator

__all__ = [
    'MODEL_NAMES', 'CommandError', 'Dac', 'DeadZone', 'DzPlantError', 'Measurement',
    'ParameterError', 'PlantModel', 'PlantSimulator', 'SensorConfig', 'deadzone_output',
    'from_paper001', 'make_model', 'model_class', 'quantize',
]
