"""Scenario files (``config/<scenario>.yaml``) and the offline closed loop.

A scenario file is a ROS 2 parameter file with one section per node (``plant:``,
``controller:``, ``identify:``, ``run:``), each under ``ros__parameters``. The same file is passed
to the nodes with ``--ros-args --params-file`` and read here for offline runs, so an offline run
and a ROS run of a scenario use identical parameters.

The offline closed loop of a scenario is :func:`dz_control.simulate.simulate`.

Files are read by :mod:`dz_control.paramyaml` (rcl's reading of numbers, size and alias limits,
UTF-8 only), and each node of a run gets the sections a ROS node of that name would get
(:func:`resolve_sections`): ``plant:``, ``/plant:``, ``/**:``, ``/axis1/plant:``, ``/*/plant:``,
``/**/plant:``..., the matching ones applied in file order as rclpy does. Sections no node of
:data:`SECTIONS` could take, unknown ``run.`` / ``identify.`` keys, and keys of a wildcard
section that no node of the run declares are refused, naming them (the plant and controller
sections are checked against their schemas when the nodes or the offline loop resolve them), so
a misspelled ``plnat:`` never falls back to the defaults silently; so is a file whose sections
for a node are all for other namespaces (``plant:`` read for the namespace ``axis1``).
"""
from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from dz_control.controllers import controller_class
from dz_control.paramyaml import (
    flatten,
    load_param_text,
    node_fqn,
    node_matches,
    node_sections,
    read_param_file,
)
from dz_plant.errors import ParameterError

__all__ = [
    'run_flag',
    'SCENARIOS',
    'SECTIONS',
    'apply_overrides',
    'check_namespace',
    'check_sections',
    'config_dir',
    'flatten',
    'load_scenario',
    'read_sections',
    'resolve_sections',
    'scenario_namespaces',
    'scenario_path',
    'select_controller',
]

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
RUN_KEYS = ('duration_s', 'loop_link', 'min_on_time_ratio', 'record_rings')


def run_flag(run: Mapping[str, Any], key: str, default: bool) -> bool:
    """The boolean ``run.<key>`` option (``default`` when absent).

    Raises:
        ParameterError: it is not a boolean.
    """
    value = run.get(key, default)
    if not isinstance(value, bool):
        raise ParameterError(f'run.{key} must be true or false, got {value!r}')
    return value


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


def load_scenario(name_or_path: str | os.PathLike[str],
                  namespace: str = '') -> dict[str, dict[str, Any]]:
    """Read a scenario (a name in ``config/`` or any parameter file) into
    ``{node_name: {param: value}}``: what each node of :data:`SECTIONS` gets in ``namespace``
    (:func:`resolve_sections`).

    Raises:
        ParameterError: The file is missing, unreadable, too large, not UTF-8, not YAML, or
            has an unknown section or key (named); see :func:`resolve_sections`.
    """
    path = scenario_path(name_or_path)
    return resolve_sections(read_sections(path), str(path), namespace)


def read_sections(path: str | os.PathLike[str]) -> dict[str, dict[str, Any]]:
    """Any ROS 2 parameter file as ``{section: {param: value}}``, sections named and merged as
    rcl does (:func:`dz_control.paramyaml.node_sections`: ``/**``, ``/ns/node``, ``plant`` as
    written; nested ``ns: {node: ...}`` joined to ``ns/node``).

    Raises:
        ParameterError: The file is unreadable, too large, not UTF-8 or not a parameter file.
    """
    return node_sections(read_param_file(Path(path)), str(path))


#: Parameters every ROS node has; a wildcard section may hold them.
_BUILTIN = frozenset({'use_sim_time', 'start_type_description_service'})


def _schema_keys(node: str, values: Mapping[str, Any]) -> frozenset[str] | None:
    """The parameters ``node`` declares given its ``values`` (the plant's ``model``, the
    controller's ``controller`` select the schema); None when the selector is not valid (the
    node or the offline loop then refuses it, naming it)."""
    known = _known_keys(node)
    if known is not None:
        return frozenset(known)
    try:
        if node == 'plant':
            from dz_plant.config import plant_defaults
            return frozenset(plant_defaults(values.get('model', 'pmsm'))) | _BUILTIN
        from dz_control.config import controller_defaults
        return frozenset(controller_defaults(values.get('controller', 'afrc'))) | _BUILTIN
    except (ParameterError, TypeError):
        return None


def _last_token(section: str) -> str:
    return section.rstrip('/').rsplit('/', 1)[-1]


def resolve_sections(raw: Mapping[str, Mapping[str, Any]], where: str,
                     namespace: str = '') -> dict[str, dict[str, Any]]:
    """The parameters each node of :data:`SECTIONS`, in ``namespace``, gets from ``raw``
    (:func:`read_sections`), as rclpy gives them (:func:`dz_control.paramyaml.parameters_for`:
    the matching sections in file order, later ones winning).

    A section with a wildcard (``/**``, ``/*/plant``) gives a node only the parameters that
    node declares, so one ``/**:`` can hold parameters of several nodes.

    ROS's own node parameters (``use_sim_time``, ``start_type_description_service``) are left
    out: they are rcl's, not the nodes' schema, and dz-run sets ``use_sim_time`` by the clock
    mode.

    Returns:
        ``{node: {param: value}}`` for each node at least one section applies to.

    Raises:
        ParameterError: naming a section no node of :data:`SECTIONS` could take in any
            namespace (``plnat:``), a wildcard section's keys no node of the run declares, a
            node whose sections are all for other namespaces, or an unknown ``run.`` /
            ``identify.`` key.
    """
    out: dict[str, dict[str, Any]] = {}
    known: dict[str, frozenset[str] | None] = {}
    for node in SECTIONS:
        fqn = node_fqn(node, namespace)
        matched = [(name, params) for name, params in raw.items() if node_matches(name, fqn)]
        if not matched:
            continue
        merged: dict[str, Any] = {}
        for _, params in matched:
            merged.update(params)
        keys = known[node] = _schema_keys(node, merged)
        values: dict[str, Any] = {}
        for name, params in matched:
            values.update(params if '*' not in name or keys is None
                          else {k: v for k, v in params.items() if k in keys})
        # ROS's own node parameters (use_sim_time...) are no part of a node's schema: a node
        # started with the file gets them from rcl; dz-run sets use_sim_time itself by the
        # clock mode (lockstep: sim time on the plant's /clock), so here they are dropped
        # rather than refused as unknown.
        out[node] = {k: v for k, v in values.items() if k not in _BUILTIN}
    for name, params in raw.items():
        if '*' not in _last_token(name) and _last_token(name) not in SECTIONS:
            raise ParameterError(f'{where}: unknown section {name!r} (known: '
                                 f'{", ".join(SECTIONS)}, in any namespace, and wildcards)')
        takers = [n for n in known if node_matches(name, node_fqn(n, namespace))]
        if '*' in name and takers and all(known[n] is not None for n in takers):
            declared = frozenset().union(*(known[n] or () for n in takers)) | _BUILTIN
            unknown = sorted(set(params) - declared)
            if unknown:
                raise ParameterError(
                    f'{where}: section {name!r}: no node of the run ({", ".join(takers)}) '
                    f'declares {", ".join(unknown)}')
    for node in SECTIONS:
        others = [n for n in raw if _last_token(n) == node]
        if node not in out and others:
            fqn = node_fqn(node, namespace)
            raise ParameterError(f'{where}: no section applies to {fqn} (its sections: '
                                 f'{", ".join(others)}); write {fqn}:, /**/{node}: or /**:')
    check_sections(out, where)
    return out


_NAMESPACE_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')


def check_namespace(namespace: str) -> str:
    """``namespace`` without its leading and trailing ``/`` (``'/axis1/'`` -> ``'axis1'``),
    checked as rcl checks a namespace (name tokens separated by ``/``; ``''`` is the root).

    Raises:
        ParameterError: a token that is not a ROS name (``1axis``, ``a-b``, ``a//b``).
    """
    ns = namespace.strip('/')
    if ns and not all(_NAMESPACE_TOKEN.fullmatch(t) for t in ns.split('/')):
        raise ParameterError(f'namespace {namespace!r} is not a ROS namespace (name tokens of '
                             'letters, digits and _, not starting with a digit, separated by /)')
    return ns


def scenario_namespaces(name_or_path: str | os.PathLike[str]) -> list[str]:
    """The namespaces a scenario file names a plant in, in file order: ``['axis1', 'axis2']``
    for ``/axis1/plant:`` and ``/axis2/plant:`` (or ``axis1: {plant: ...}``), ``['']`` for a
    file whose plant sections are for the root namespace or wildcards only (``plant:``,
    ``/**/plant:``): one axis of ``dz-run`` for each.

    A plant section with a wildcard in its namespace (``/*/plant:``) names no axis: it gives
    parameters to the axes named elsewhere. A file naming plants both at the root and in
    namespaces runs the root one too (``''`` first).

    Raises:
        ParameterError: the file cannot be read (see :func:`read_sections`).
    """
    found: list[str] = []
    for section in read_sections(scenario_path(name_or_path)):
        if _last_token(section) != 'plant' or '*' in section:
            continue
        ns = section.strip('/').rpartition('/')[0]
        if ns not in found:
            found.append(ns)
    if not found:
        return ['']
    return sorted(found, key=lambda n: n != '')  # the root axis first, the others in order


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
