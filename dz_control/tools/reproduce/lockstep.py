"""One case of ``dz-run reproduce`` run in lockstep through the nodes and recorded (rclpy).

:func:`run_case` runs the plant and controller nodes in one process
(:func:`dz_control.ros.compose.run_scenario`), records the run to a bag and reads its figures
back (:func:`~dz_control.tools.reproduce.measures.metrics_for`).
"""
from __future__ import annotations

import copy
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from dz_control.analysis import load_run
from dz_control.ros.compose import run_scenario
from dz_control.scenario import scenario_path
from dz_control.tools.reproduce.cases import Case, case_sections
from dz_control.tools.reproduce.measures import metrics_for
from dz_control.errors import RecordingError

__all__ = ['run_case']


def run_case(case: Case, bag: Path, *, sections: dict[str, dict[str, Any]] | None = None,
             param_files: Sequence[Path] = ()) -> dict[str, Any]:
    """Run one case in lockstep through the nodes, record it to ``bag``, return its figures.

    Args:
        case: The experiment.
        bag: Bag directory to create (must not exist).
        sections: Parameters to run instead of
            :func:`~dz_control.tools.reproduce.cases.case_sections` (C4 identified).
        param_files: Extra parameter files to embed in the bag.

    Returns:
        :func:`~dz_control.tools.reproduce.measures.metrics_for` of the recorded bag, plus
        ``wall_s`` (s) and ``run``, the bag's :class:`~dz_control.analysis.RunData`.
    """
    sections = case_sections(case) if sections is None else sections
    result = run_scenario(case.name, copy.deepcopy(sections), out_dir=bag, record=True,
                          param_files=[scenario_path(case.scenario), *param_files])
    if result.summary.get('recording_loss'):
        raise RecordingError(f'{case.name}: the recorder lost messages '
                             f'({result.summary["recording_loss"]})')
    run = load_run(bag)
    figures = metrics_for(case, run, sections)
    figures['wall_s'] = result.wall_s
    figures['run'] = run
    if not case.group.startswith('delay'):
        figures['extra']['summary_tracking_rmse'] = result.summary['tracking_rmse']
    return figures
