"""Issue 3 acceptance: real plant and controller nodes in one executor, lockstep, through DDS."""
from __future__ import annotations

import numpy as np
import pytest

from dz_control.run import run_scenario, select_controller
from dz_control.scenario import load_scenario


def _run(scenario: str, duration: float, controller: str | None = None,
         inverse: str | None = None):
    sections = load_scenario(scenario)
    sections['plant']['clock_mode'] = 'lockstep'
    sections['plant']['duration_s'] = duration
    sections['run']['duration_s'] = duration
    if controller is not None:
        select_controller(sections['controller'], controller)
    if inverse is not None:
        sections['controller']['inverse'] = inverse
    return run_scenario(scenario, sections, stall_timeout_s=20.0)


def test_pmsm_c4_tracks_reference_in_lockstep():
    result = _run('pmsm', 2.0, controller='afrc', inverse='smooth')
    s = result.summary
    assert result.steps == 4000 and s['samples'] == 4000
    assert s['rejected'] == 0 and s['late'] == 0
    assert s['tracking_rmse'] < 2e-4, s


@pytest.mark.slow
@pytest.mark.parametrize('scenario', ['delay_example_1', 'delay_example_2'])
def test_delay_examples_bounded_and_converge(scenario):
    result = _run(scenario, 10.0)
    assert np.all(np.isfinite(result.samples['error']))
    s = result.summary
    assert s['max_error'] < 10.0, s
    assert s['final_error'] < 0.05, s


@pytest.mark.slow
@pytest.mark.parametrize('scenario', ['cart_pendulum', 'furuta'])
@pytest.mark.parametrize('controller,inverse', [('pddz', 'nonsmooth'), ('pd_gravity', 'none')])
def test_pendulums_stabilized(scenario, controller, inverse):
    result = _run(scenario, 10.0, controller=controller, inverse=inverse)
    s = result.summary
    # The pendulum angle stays near upright for the whole run and ends close to the set point.
    assert s['max_error'] < 0.3, s
    assert s['final_error'] < 0.05, s
