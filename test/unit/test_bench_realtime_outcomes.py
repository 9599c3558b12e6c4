"""dz-bench realtime's runs (dz_control/ros/probes.py: realtime_once): a run that could not
start is an outcome of its own, with why, not the end of the whole bench (session 14: one
unanswered plant/reset aborted an invocation and lost the runs before it)."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from dz_control.errors import RunError
from dz_control.ros import probes
from dz_plant.errors import DriveFault


@pytest.mark.parametrize(('error', 'outcome'), [
    (RunError('plant/reset was not answered: the run could not start at sample 0'), 'no_start'),
    (DriveFault('plant faulted before the run started (while streaming)'), 'fault'),
])
def test_a_run_that_never_started_is_counted_with_its_reason(monkeypatch: pytest.MonkeyPatch,
                                                             tmp_path: Path, error: Exception,
                                                             outcome: str) -> None:
    def run_scenario(*_a: Any, **_k: Any) -> Any:
        raise error
    monkeypatch.setattr(probes, 'run_scenario', run_scenario)
    out = probes.realtime_once({}, tmp_path)
    assert out == {'outcome': outcome, 'fault': str(error)}
    assert 'on_time_ratio' not in out   # no figure: left out of the medians
    json.dumps(out, allow_nan=False)
