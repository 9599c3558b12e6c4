"""The experiments of ``dz-run reproduce``: the published numbers, the cases and their parameters.

A :class:`Case` names a scenario file and the controller and inverse it runs;
:func:`case_sections` turns it into the parameter sections the nodes and the batch engine take.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from dz_control.scenario import load_scenario, select_controller

__all__ = ['CASES', 'ESTIMATES', 'IDENTIFIED', 'PUBLISHED', 'Case', 'case_sections']


#: Published numbers, paper 000 Tables 1 (cart pendulum) and 2 (Furuta), eq. 27 over 10 s.
PUBLISHED: dict[str, dict[str, dict[str, float]]] = {
    'table1': {'PD': {'rmse_x': 4.2487e-4, 'rmse_u': 15.5044},
               'PDDZ': {'rmse_x': 2.1995e-4, 'rmse_u': 7.7534}},
    'table2': {'PD': {'rmse_x': 3.7760e-4, 'rmse_u': 13.6043},
               'PDDZ': {'rmse_x': 2.0158e-4, 'rmse_u': 6.8328}},
}


@dataclass(frozen=True)
class Case:
    """One experiment: a scenario file with the controller and inverse it runs.

    Attributes:
        group: Key of ``results.json`` (``table1``, ``delay_example_1``, ``pmsm``...).
        label: Row of the group (``PD``, ``C2``...); ``''`` for a one-run group.
        scenario: Scenario name in ``config/``.
        controller: Controller to switch to, ``None`` = the file's (gains dropped by
            :func:`~dz_control.scenario.select_controller` when the gain set differs).
        inverse: Inverse to use, ``None`` = the file's.
    """

    group: str
    label: str
    scenario: str
    controller: str | None = None
    inverse: str | None = None

    @property
    def name(self) -> str:
        """Bag and figure name."""
        return f'{self.group}_{self.label}' if self.label else self.group


#: Every lockstep run, in run order. PD is the Lewis et al. baseline of paper 000: PD with
#: gravity compensation, its own printed gains (400, 20; the dataclass defaults), no inverse.
#: C1-C4 are paper 002 section 4.3; the rest of each controller section is the file's.
CASES: tuple[Case, ...] = (
    Case('table1', 'PD', 'cart_pendulum', 'pd_gravity', 'none'),
    Case('table1', 'PDDZ', 'cart_pendulum'),
    Case('table2', 'PD', 'furuta', 'pd_gravity', 'none'),
    Case('table2', 'PDDZ', 'furuta'),
    Case('delay_example_1', '', 'delay_example_1'),
    Case('delay_example_2', '', 'delay_example_2'),
    Case('pmsm', 'C1', 'pmsm', 'afrc', 'none'),
    Case('pmsm', 'C2', 'pmsm', 'afrc', 'nonsmooth'),
    Case('pmsm', 'C3', 'pmsm', 'arc', 'smooth'),
    Case('pmsm', 'C4', 'pmsm', 'afrc', 'smooth'),
)

#: C4 with the identified dead-zone (the identification runs first).
IDENTIFIED = Case('pmsm', 'C4_identified', 'pmsm', 'afrc', 'smooth')

#: The dead-zone parameters an inverse estimates: the slopes ``m_p``, ``m_n`` (effort per
#: volt, N m/V or N/V) and the breakpoints ``b_p``, ``b_n`` (V).
ESTIMATES = ('m_p', 'b_p', 'm_n', 'b_n')


def case_sections(case: Case) -> dict[str, dict[str, Any]]:
    """The scenario file's sections with the case's controller and inverse."""
    sections = {k: dict(v) for k, v in load_scenario(case.scenario).items()}
    ctrl = sections.setdefault('controller', {})
    if case.controller is not None:
        select_controller(ctrl, case.controller)
    if case.inverse is not None:
        ctrl['inverse'] = case.inverse
    run = sections.setdefault('run', {})
    run['duration_s'] = float(run.get('duration_s', 10.0))
    sections['plant']['duration_s'] = run['duration_s']
    return sections
