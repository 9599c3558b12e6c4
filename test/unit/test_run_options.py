"""dz-run's parameter overrides (no ROS needed)."""
from __future__ import annotations

import pytest

from dz_control.scenario import select_controller
from dz_control.scenario import load_scenario


def test_switch_to_controller_with_other_gains_drops_file_gains():
    ctrl = load_scenario('cart_pendulum')['controller']
    assert ctrl['controller'] == 'pddz'
    select_controller(ctrl, 'pd_gravity')
    assert ctrl['controller'] == 'pd_gravity'
    assert not any(k.startswith('gains.') for k in ctrl)


def test_switch_between_controllers_sharing_gains_keeps_them():
    ctrl = load_scenario('pmsm')['controller']
    cap = ctrl['gains.robust_gain_limit']
    select_controller(ctrl, 'arc')
    assert ctrl['controller'] == 'arc'
    assert ctrl['gains.robust_gain_limit'] == cap


def test_unknown_controller_is_named():
    from dz_plant.errors import ParameterError
    with pytest.raises(ParameterError, match='controller must be one of'):
        select_controller(load_scenario('pmsm')['controller'], 'lqr')


@pytest.mark.parametrize('scenario', ['pmsm', 'cart_pendulum', 'furuta', 'delay_example_1',
                                      'delay_example_2'])
def test_analysis_names_are_unique_for_every_controller(scenario):
    """A reader keys controller/analysis by name: a duplicated name would mix two signals."""
    from dz_control.config import build_control_law
    from dz_control.ros.controller_node import analysis_names
    law, _ = build_control_law(load_scenario(scenario)['controller'])
    model = law.controller.model
    out = law.compute(0.0, [0.01] * len(model.joint_names), [0.0] * len(model.joint_names), 5e-4)
    names = analysis_names(out.signals)
    assert len(names) == len(set(names)), names
    assert analysis_names({'error': 1.0, 'z': 2.0})[-2:] == ['controller_error', 'z']
