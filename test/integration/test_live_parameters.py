"""Run-time parameter changes: the safe ones apply, the rest are refused with a reason."""
from __future__ import annotations

from rclpy.parameter import Parameter

from dz_control.ros.controller_node import ControllerNode
from dz_plant.ros.plant_node import PlantNode


def test_controller_gains_and_estimates_are_live(context):
    node = ControllerNode(context=context)
    try:
        ok = node.set_parameters([Parameter('gains.k_a', value=0.8),
                                  Parameter('deadzone.m_p', value=35.0),
                                  Parameter('k_dz', value=200.0)])
        assert all(r.successful for r in ok), ok
        assert node.law.controller.params.k_a == 0.8
        assert node.law.estimate.m_p == 35.0 and node.law.k_dz == 200.0
        bad = node.set_parameters([Parameter('gains.k_z', value=-1.0)])[0]
        assert not bad.successful and 'gains.k_z' in bad.reason
        assert node.law.controller.params.k_z == 1000.0  # unchanged
        frozen = node.set_parameters([Parameter('controller', value='arc')])[0]
        assert not frozen.successful and 'read-only' in frozen.reason
        bad_est = node.set_parameters([Parameter('deadzone.b_n', value=0.5)])[0]
        assert not bad_est.successful and 'deadzone.b_n' in bad_est.reason
        assert node.law.estimate.b_n == -0.063
    finally:
        node.destroy_node()


def test_plant_deadzone_is_live_and_physics_is_not(context):
    node = PlantNode(parameter_overrides={'clock_mode': 'lockstep'}, context=context)
    try:
        ok = node.set_parameters([Parameter('deadzone.b_p', value=0.1)])[0]
        assert ok.successful, ok.reason
        assert node.sim.deadzone.b_p == 0.1
        bad = node.set_parameters([Parameter('deadzone.b_p', value=-0.1)])[0]
        assert not bad.successful and 'deadzone.b_p' in bad.reason
        assert node.sim.deadzone.b_p == 0.1
        frozen = node.set_parameters([Parameter('physics.inertia', value=1.0)])[0]
        assert not frozen.successful and 'read-only' in frozen.reason
    finally:
        node.destroy_node()
