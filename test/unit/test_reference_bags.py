"""The committed reference bags stay readable and agree with their run summaries."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from dz_control.analysis import compute_metrics, load_run

REFERENCE = Path(__file__).resolve().parents[2] / 'bags' / 'reference'
SCENARIOS = ('pmsm', 'cart_pendulum', 'furuta', 'delay_example_1', 'delay_example_2')


@pytest.mark.parametrize('scenario', SCENARIOS)
def test_reference_bag_matches_its_summary(scenario):
    bag = REFERENCE / scenario
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    summary = json.loads((bag / 'summary.json').read_text())
    metrics = compute_metrics(load_run(bag))
    assert metrics.tracking_rmse == pytest.approx(summary['tracking_rmse'], rel=1e-9)
    assert metrics.control_rmse == pytest.approx(summary['control_rmse'], rel=1e-9)
