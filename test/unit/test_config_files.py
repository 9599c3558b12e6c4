"""Every scenario file mirrors every parameter its nodes declare, and builds."""
from __future__ import annotations

import pytest

from dz_control.config import build_control_law, controller_defaults
from dz_control.scenario import SCENARIOS, config_dir, load_scenario
from dz_plant.config import build_plant, plant_defaults


@pytest.mark.parametrize('scenario', SCENARIOS)
def test_plant_section_mirrors_declared_defaults(scenario):
    plant = load_scenario(scenario)['plant']
    assert set(plant) == set(plant_defaults(plant['model'])), 'plant: keys differ from schema'
    build_plant(plant)


@pytest.mark.parametrize('scenario', SCENARIOS)
def test_controller_section_mirrors_declared_defaults(scenario):
    ctrl = load_scenario(scenario)['controller']
    assert set(ctrl) == set(controller_defaults(ctrl['controller'])), 'controller: keys differ'
    build_control_law(ctrl)


@pytest.mark.parametrize('scenario', SCENARIOS)
def test_run_section_has_duration(scenario):
    assert load_scenario(scenario)['run']['duration_s'] > 0


def test_config_dir_holds_every_scenario():
    names = {p.stem for p in config_dir().glob('*.yaml')}
    assert set(SCENARIOS) <= names
