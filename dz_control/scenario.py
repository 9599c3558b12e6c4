"""Scenario files (``config/<scenario>.yaml``) and the offline closed loop.

A scenario file is a ROS 2 parameter file with one section per node (``plant:``,
``controller:``, ``identify:``, ``run:``), each under ``ros__parameters``. The same file is passed
to the nodes with ``--ros-args --params-file`` and read here for offline runs, so an offline run
and a ROS run of a scenario use identical parameters.

The offline closed loop of a scenario is :func:`dz_control.simulate.simulate`.

Files are read by :mod:`dz_control.paramyaml` (rcl's reading of numbers, size and alias limits,
UTF-8 only). Sections other than :data:`SECTIONS` and unknown ``run.`` / ``identify.`` keys are
refused, naming them (the plant and controller sections are checked against their schemas when
the nodes or the offline loop resolve them), so a misspelled ``plnat:`` never falls back to the
defaults silently.
"""
from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from dz_control.controllers import controller_class
from dz_control.paramyaml import load_param_text, read_param_file
from dz_plant.errors import ParameterError

__all__ = ['SCENARIOS', 'apply_overrides', 'config_dir', 'load_scenario', 'scenario_path',
           'select_controller', 'SECTIONS', 'check_sections']

#: Scenario names shipped in ``config/``.
SCENARIOS = ('pmsm', 'cart_pendulum', 'furuta', 'delay_example_1', 'delay_example_2')


def config_dir() -> Path:
    """The directory holding the scenario files.

    ``DZ_SERVO_CONFIG_DIR`` overrides; then the installed ``share/dz_servo/config`` (colcon or
    pip with data files); then the source tree's ``config/``.
    """
    env = os.environ.get('DZ_SERVO_CONFIG_DIR')
    if env:
        return Path(env)
    source = Path(__file__).resolve().parents[1] / 'config'
    if source.is_dir():
        return source
    try:
        # Optional: only a colcon/ament install has the index (a pip install has not).
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('dz_servo')) / 'config'
    except Exception:  # noqa: BLE001 - ament index missing or package not registered
        return source


def scenario_path(name_or_path: str | os.PathLike[str]) -> Path:
    """Resolve a scenario name (``pmsm``) or a path to a parameter file."""
    p = Path(name_or_path)
    if p.suffix in ('.yaml', '.yml') or p.exists():
        if not p.is_file():
            raise ParameterError(f'scenario file {p} does not exist')
        return p
    candidate = config_dir() / f'{name_or_path}.yaml'
    if not candidate.is_file():
        raise ParameterError(
            f'unknown scenario {str(name_or_path)!r}: no {candidate}; known: {", ".join(SCENARIOS)}')
    return candidate


#: The node sections a scenario file may hold.
SECTIONS = ('plant', 'controller', 'identify', 'run')
#: The parameters of the ``run:`` section.
RUN_KEYS = ('duration_s', 'min_on_time_ratio')


def _known_keys(node: str) -> tuple[str, ...] | None:
    """The parameter names of ``node`` checked here (None: checked by the node's schema)."""
    if node == 'run':
        return RUN_KEYS
    if node == 'identify':
        from dz_control.identification.config import identify_defaults
        return tuple(identify_defaults())
    return None


def check_sections(sections: Mapping[str, Mapping[str, Any]], where: str) -> None:
    """Refuse unknown sections and unknown ``run.`` / ``identify.`` parameters, naming them.

    Raises:
        ParameterError: The first unknown section or the unknown keys of one.
    """
    for node, params in sections.items():
        if node not in SECTIONS:
            raise ParameterError(f'{where}: unknown section {node!r} (known: '
                                 f'{", ".join(SECTIONS)})')
        known = _known_keys(node)
        unknown = sorted(set(params) - set(known)) if known is not None else []
        if unknown:
            raise ParameterError(f'{where}: unknown {node} parameter(s): '
                                 + ', '.join(f'{node}.{k}' for k in unknown)
                                 + f' (known: {", ".join(known or ())})')


def load_scenario(name_or_path: str | os.PathLike[str]) -> dict[str, dict[str, Any]]:
    """Read a scenario file into ``{node_name: {param: value}}`` (the ``ros__parameters``).

    Raises:
        ParameterError: The file is missing, unreadable, too large, not UTF-8, not YAML, or
            has an unknown section or ``run.`` / ``identify.`` key (named).
    """
    path = scenario_path(name_or_path)
    out = read_sections(path)
    check_sections(out, str(path))
    return out


def read_sections(path: str | os.PathLike[str]) -> dict[str, dict[str, Any]]:
    """Any ROS 2 parameter file as ``{section: {param: value}}``, sections as written
    (``/**``, ``/ns/node`` ...): what a node executable's ``--params-file`` reads.

    Raises:
        ParameterError: The file is unreadable, too large, not UTF-8 or not a parameter file.
    """
    data = read_param_file(Path(path))
    if not isinstance(data, dict):
        raise ParameterError(f'{path}: expected a mapping of node sections')
    out: dict[str, dict[str, Any]] = {}
    for node, section in data.items():
        if not isinstance(section, dict) or not isinstance(section.get('ros__parameters'), dict):
            raise ParameterError(f'{path}: section {node!r} has no ros__parameters mapping')
        out[str(node)] = flatten(section['ros__parameters'])
    return out


def flatten(params: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Flatten nested parameter mappings to dotted names, as ROS does for parameter files."""
    out: dict[str, Any] = {}
    for key, value in params.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def select_controller(ctrl: dict[str, Any], name: str) -> None:
    """Switch a controller section to ``name``.

    The file's ``gains.*`` belong to the file's controller. When the new controller has another
    gain set (PDDZ -> PD) they are dropped, so it runs with its own printed gains unless an
    override gives others; when it shares the gain set (AFRC -> ARC, the paper's "same
    parameters where they have the same meaning") they are kept.
    """
    old = ctrl.get('controller', 'afrc')
    if old != name and controller_class(old).params_type is not controller_class(name).params_type:
        for key in [k for k in ctrl if k.startswith('gains.')]:
            del ctrl[key]
    ctrl['controller'] = name


#: Sections ``--set NODE.PARAM=VALUE`` may address.
OVERRIDE_NODES = ('plant', 'controller', 'run', 'identify')


def apply_overrides(sections: dict[str, dict[str, Any]], *, controller: str | None = None,
                    inverse: str | None = None, clock_mode: str | None = None,
                    sets: Sequence[str] = ()) -> None:
    """Apply the command-line overrides shared by ``dz-run``, ``dz-run sweep`` and ``dz-bench``.

    Args:
        sections: Scenario sections, modified in place.
        controller: Switch controllers (see :func:`select_controller`).
        inverse: Inverse kind for the controller.
        clock_mode: The plant's clock mode.
        sets: ``NODE.PARAM=VALUE`` items; the value is read as rcl reads ``-p`` values
            (:mod:`dz_control.paramyaml`: ``1e-3``, ``[1, 2]``, ``true``).

    Raises:
        ParameterError: for a malformed item, an unknown section, or an unknown ``run.`` /
            ``identify.`` parameter.
    """
    if controller is not None:
        select_controller(sections.setdefault('controller', {}), controller)
    if inverse is not None:
        sections.setdefault('controller', {})['inverse'] = inverse
    if clock_mode is not None:
        sections.setdefault('plant', {})['clock_mode'] = clock_mode
    for item in sets:
        key, sep, raw = item.partition('=')
        node, dot, name = key.partition('.')
        if not sep or not dot or node not in OVERRIDE_NODES:
            raise ParameterError(f'--set expects NODE.PARAM=VALUE with NODE one of '
                                 f'{"|".join(OVERRIDE_NODES)}, got {item!r}')
        value = load_param_text(raw, f'--set {key}')
        if value is None:
            raise ParameterError(f'--set {key}: no value')
        known = _known_keys(node)
        if known is not None and name not in known:
            raise ParameterError(f'--set {key}: unknown {node} parameter {name!r} (known: '
                                 f'{", ".join(known)})')
        sections.setdefault(node, {})[name] = value
