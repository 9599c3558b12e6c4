"""Scenario files (``config/<scenario>.yaml``) and the offline closed loop.

A scenario file is a ROS 2 parameter file with one section per node (``plant:``,
``controller:``, ``identify:``, ``run:``), each under ``ros__parameters``. The same file is passed
to the nodes with ``--ros-args --params-file`` and read here for offline runs, so an offline run
and a ROS run of a scenario use identical parameters.

:func:`simulate` runs the sampled closed loop without ROS, with the very same objects the nodes
use (:class:`~dz_plant.simulator.PlantSimulator`, :class:`~dz_control.config.ControlLaw`) and
the same ordering: measure state ``k``, compute the command, hold it over ``[t_k, t_{k+1})``.
"""
from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from dz_control.config import build_control_law
from dz_control.controllers import controller_class
from dz_plant.config import build_plant
from dz_plant.errors import ParameterError

__all__ = ['SCENARIOS', 'Trace', 'apply_overrides', 'config_dir', 'load_scenario', 'scenario_path',
           'select_controller', 'simulate']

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


def load_scenario(name_or_path: str | os.PathLike[str]) -> dict[str, dict[str, Any]]:
    """Read a scenario file into ``{node_name: {param: value}}`` (the ``ros__parameters``)."""
    path = scenario_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ParameterError(f'could not parse {path}: {err}') from None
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
        sets: ``NODE.PARAM=VALUE`` items; the value is parsed as YAML (``1e-3``, ``[1, 2]``,
            ``true``).

    Raises:
        ParameterError: for a malformed item or an unknown section.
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
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError as err:
            raise ParameterError(f'--set {key}: cannot parse {raw!r}: {err}') from None
        sections.setdefault(node, {})[name] = value


@dataclass
class Trace:
    """Time series of an offline closed-loop run, one row per sample ``k``.

    Attributes:
        t: Sample times (s), shape ``(N,)``.
        position: Measured joint positions, ``(N, n_joints)``.
        velocity: Measured joint velocities, ``(N, n_joints)``.
        true_state: True plant state, ``(N, n_states)``.
        reference: ``x_d(t_k)``, ``(N,)``.
        error: Tracking error of the regulated joint, ``(N,)``.
        effort: Desired effort before the inverse, ``u`` (N m), ``(N,)``.
        voltage: Command after the inverse (V), ``(N,)``.
        applied_voltage: DAC output (V), ``(N,)``.
        torque: Actuator output ``DZ(V)`` reported by the torque sensor, ``(N,)``.
        signals: Controller internals, one array per name.
    """

    t: NDArray[np.float64]
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    true_state: NDArray[np.float64]
    reference: NDArray[np.float64]
    error: NDArray[np.float64]
    effort: NDArray[np.float64]
    voltage: NDArray[np.float64]
    applied_voltage: NDArray[np.float64]
    torque: NDArray[np.float64]
    signals: dict[str, NDArray[np.float64]]


def simulate(plant_params: Mapping[str, Any], controller_params: Mapping[str, Any],
             duration_s: float) -> Trace:
    """Run the sampled closed loop offline for ``duration_s`` of sim time.

    Args:
        plant_params: Flat plant parameters (``plant`` section of a scenario).
        controller_params: Flat controller parameters (``controller`` section).
        duration_s: Sim time (s); ``round(duration_s * rate_hz)`` samples are produced.
    """
    cfg, sim = build_plant(plant_params)
    law, _ = build_control_law(controller_params)
    n = int(round(duration_s * cfg.rate_hz))
    dt = sim.dt
    cols: dict[str, list[Any]] = {k: [] for k in (
        't', 'position', 'velocity', 'true_state', 'reference', 'error', 'effort', 'voltage',
        'applied_voltage', 'torque')}
    signals: dict[str, list[float]] = {}
    for _ in range(n):
        m = sim.measure()
        out = law.compute(m.t, m.position, m.velocity, dt)
        cols['t'].append(m.t)
        cols['position'].append(m.position)
        cols['velocity'].append(m.velocity)
        cols['true_state'].append(sim.state)
        cols['reference'].append(out.reference.position)
        cols['error'].append(out.error)
        cols['effort'].append(out.effort)
        cols['voltage'].append(out.voltage)
        cols['applied_voltage'].append(m.voltage)
        cols['torque'].append(m.effort[sim.model.actuated_joint])
        for key, value in out.signals.items():
            signals.setdefault(key, []).append(value)
        sim.step(out.voltage)
    arrays = {k: np.asarray(v, dtype=float) for k, v in cols.items()}
    return Trace(signals={k: np.asarray(v) for k, v in signals.items()}, **arrays)
