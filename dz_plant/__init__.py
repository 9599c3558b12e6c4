"""dz_plant: the servo-drive plant emulator (pure NumPy core plus the ROS 2 plant node).

The core (dead-zone, models, integrator, sensors, simulator) has no rclpy import; only
:mod:`dz_plant.ros.plant_node` uses ROS.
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
