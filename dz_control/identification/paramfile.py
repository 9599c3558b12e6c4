"""The ROS 2 parameter file of the identified dead-zone (``controller: deadzone.*``).

:func:`write_parameter_file` writes the estimates at full float precision, with their intervals
and the fit quality as comments, atomically; the controller reads it with
``--ros-args --params-file PATH`` and :func:`dz_control.scenario.load_scenario` reads it offline.
"""
from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from dz_control.fileio import write_text_atomic
from dz_control.identification.result import PARAMETER_NAMES, DeadZoneFit
from dz_plant.errors import ParameterError

__all__ = ['write_parameter_file']


def _yaml_float(x: float) -> str:
    """A float literal that both PyYAML (YAML 1.1) and the rcl parser read as a double."""
    s = repr(float(x))
    if 'e' in s and '.' not in s.split('e')[0]:
        # YAML 1.1 reads '1e-05' as a string; '1.0e-05' is a float everywhere.
        mantissa, exponent = s.split('e')
        s = f'{mantissa}.0e{exponent}'
    return s


def write_parameter_file(path: str | os.PathLike[str], fit: DeadZoneFit,
                         node_name: str = 'controller',
                         header: Sequence[str] = (),
                         extra: Mapping[str, float] | None = None, *,
                         overwrite: bool = False) -> Path:
    """Write a ROS 2 parameter file setting the controller's dead-zone estimates, atomically.

    The file has one section ``<node_name>: ros__parameters:`` with ``deadzone.m_p``,
    ``deadzone.b_p``, ``deadzone.m_n``, ``deadzone.b_n`` (full float precision) and the
    intervals and fit quality as comments, so it can be passed to the controller with
    ``--ros-args --params-file PATH`` after the scenario file, or read by
    :func:`dz_control.scenario.load_scenario`. Written to a temporary file in the same directory
    and moved over ``path`` with :func:`os.replace`: a reader never sees a partial file, and a
    failure leaves any previous file untouched.

    Args:
        path: Destination file.
        fit: The fit to write.
        node_name: Section name (the controller node's name).
        header: Extra comment lines (e.g. the data source).
        extra: Further float parameters for the same section.
        overwrite: Replace an existing file (``--force``); else an existing ``path`` (a
            scenario file, say) is an :class:`~dz_control.errors.OutputExistsError`.

    Returns:
        The path written.
    """
    path = Path(path)
    lines = ['# Dead-zone estimates identified by dz-identify (dz_control.identification).']
    lines += [f'# {h}' for h in header]
    lines += [f'# {s}' for s in fit.summary_lines()]
    lines.append(f'# method: {fit.method}')
    lines += [f'{node_name}:', '  ros__parameters:']
    for name, value in zip(PARAMETER_NAMES, fit.values):
        lo, hi = fit.ci[name]
        lines.append(f'    deadzone.{name}: {_yaml_float(value)}'
                     f'  # {round(100 * fit.confidence)}% CI [{lo:.6g}, {hi:.6g}]')
    for name, value in (extra or {}).items():
        lines.append(f'    {name}: {_yaml_float(value)}')
    text = '\n'.join(lines) + '\n'
    directory = path.parent if str(path.parent) else Path('.')
    if not directory.is_dir():
        raise ParameterError(f'output directory {directory} does not exist')
    write_text_atomic(path, text, make_parents=False, overwrite=overwrite)
    return path

