"""Text pieces shared by the sections of the reproduction report.

The scenario files' own comments quoted next to the values they explain (:func:`yaml_notes`,
:func:`yaml_header`, the keys quoted per scenario in :data:`NOTES`), a controller's gains
(:func:`gains_text`) and a relative difference as a percentage (:func:`pct`).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from dz_control.config import controller_defaults
from dz_control.scenario import scenario_path

__all__ = ['NOTES', 'gains_text', 'pct', 'yaml_header', 'yaml_notes']


def yaml_notes(scenario: str, keys: Sequence[str]) -> list[str]:
    """The scenario file's own comments on ``keys`` (``section.param``), as Markdown bullets.

    Each bullet is the file's line ``param: value  # comment`` with the full-line comments
    directly above it, so the report quotes the reason next to the value, from one source.

    Args:
        scenario: Scenario name in ``config/``.
        keys: ``section.param`` keys, in the order to quote them; absent keys are skipped.

    Returns:
        One Markdown bullet per key found.
    """
    lines = scenario_path(scenario).read_text().splitlines()
    out: list[str] = []
    for key in keys:
        section, _, param = key.partition('.')
        in_section = False
        for i, line in enumerate(lines):
            if not line.startswith((' ', '#')) and line.rstrip().endswith(':'):
                # A node section as rcl names it: plant:, /plant:, /**/plant:, /axis1/plant:.
                in_section = line.rstrip()[:-1].rstrip('/').rsplit('/', 1)[-1] == section
                continue
            stripped = line.strip()
            if not in_section or not stripped.startswith(f'{param}:'):
                continue
            above: list[str] = []
            j = i - 1
            # Full-line comments directly above, except continuations of an inline comment
            # (indented past the key column), which belong to the key before.
            while j >= 0 and lines[j].strip().startswith('#') and \
                    _indent(lines[j]) <= _indent(line):
                above.insert(0, lines[j].strip().lstrip('#').strip())
                j -= 1
            code, _, inline = stripped.partition('#')
            k = i + 1
            while k < len(lines) and lines[k].strip().startswith('#') and \
                    _indent(lines[k]) > _indent(line):
                inline += ' ' + lines[k].strip().lstrip('#').strip()
                k += 1
            block, inline = ' '.join(above), inline.strip()
            text = f'- `{section}.{code.strip()}`'
            if block and inline:
                text += f' ({inline}): {block}'
            elif block or inline:
                text += f': {block or inline}'
            out.append(text)
            break
    return out


def _indent(line: str) -> int:
    """Leading blanks of ``line``."""
    return len(line) - len(line.lstrip())


def yaml_header(scenario: str) -> str:
    """The scenario file's leading comment block, joined into one paragraph."""
    text = []
    for line in scenario_path(scenario).read_text().splitlines():
        if not line.startswith('#'):
            break
        text.append(line.lstrip('#').strip())
    return ' '.join(x for x in text if x)


#: Per scenario, the ``section.param`` keys whose values and comments the report quotes
#: (:func:`yaml_notes`).
NOTES = {
    'cart_pendulum': ('controller.controller', 'plant.rate_hz', 'plant.substeps',
                      'plant.deadzone.m_p',
                      'plant.deadzone.b_p', 'plant.deadzone.m_n', 'plant.deadzone.b_n',
                      'plant.initial_state', 'plant.physics.cart_damping',
                      'plant.sensors.torque_noise_std', 'controller.inverse', 'controller.model',
                      'controller.deadzone.m_p', 'controller.reference.kind',
                      'controller.reference.offset', 'controller.gains.k_sign'),
    'furuta': ('controller.controller', 'plant.rate_hz', 'plant.deadzone.m_p',
               'plant.initial_state',
               'plant.physics.arm_mass', 'plant.physics.arm_damping',
               'controller.deadzone.m_p', 'controller.reference.kind',
               'controller.gains.k_sign'),
    'delay_example_1': ('plant.rate_hz', 'plant.substeps', 'plant.deadzone.b_p_amp',
                        'plant.deadzone.b_n_amp', 'plant.initial_state', 'plant.physics.delay_s',
                        'plant.sensors.dac_min_v', 'plant.sensors.encoder_counts_per_rev',
                        'controller.inverse', 'controller.deadzone.b_p', 'controller.gains.g'),
    'delay_example_2': ('plant.rate_hz', 'plant.substeps', 'plant.deadzone.b_p',
                        'plant.physics.odd_even_powers', 'plant.sensors.dac_min_v',
                        'controller.inverse', 'controller.deadzone.b_p', 'controller.gains.g'),
    'pmsm': ('plant.rate_hz', 'plant.physics.friction_enabled', 'plant.physics.coulomb_friction',
             'plant.physics.static_friction', 'plant.physics.cogging_amplitude',
             'plant.physics.disturbance_amplitude', 'plant.sensors.dac_min_v',
             'plant.sensors.torque_noise_std', 'controller.controller', 'controller.k_dz',
             'controller.deadzone.m_p', 'controller.gains.theta_min',
             'controller.gains.lambda_0', 'controller.gains.eps', 'controller.gains.b_d',
             'controller.gains.effort_limit', 'controller.gains.robust_gain_limit',
             'controller.gains.fuzzy_gain_limit',
             'identify.sweep.v_min', 'identify.sweep.step_v', 'identify.sweep.settle_s',
             'identify.sweep.hold_s', 'identify.outlier_threshold'),
}


def pct(a: float, b: float) -> str:
    """``a`` relative to ``b`` as a signed percentage."""
    return f'{100.0 * (a / b - 1.0):+.1f} %'


def gains_text(sections: Mapping[str, Mapping[str, Any]]) -> str:
    """The controller's gains, ``name = value`` joined by commas (defaults where unset).

    Args:
        sections: Parameter sections; only ``controller`` is read.
    """
    ctrl = sections['controller']
    specs = controller_defaults(ctrl['controller'])
    gains = {k[6:]: ctrl.get(k, spec.default) for k, spec in specs.items()
             if k.startswith('gains.')}
    return ', '.join(f'{k} = {v:g}' if isinstance(v, float) else f'{k} = {v}'
                     for k, v in gains.items())
