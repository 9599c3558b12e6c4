"""``dz-run``: the main job. Plant + controller closed loop through ROS 2, summary, recording.

``dz-run [SCENARIO]`` (default ``pmsm``) reads ``config/<SCENARIO>.yaml``, starts the plant and
controller nodes in this process on one executor, runs for the scenario's ``run.duration_s`` of
sim time, and prints the summary (tracking RMSE, max error, control RMSE, command total
variation, late and rejected counts). Options override the file.

One process with one executor: in lockstep the loop is a ping-pong of callbacks, and keeping
both nodes in one process removes a process hop without changing what crosses DDS (the
messages still go through the middleware, so a bag and the timing are those of the real
interfaces). A run never hangs: a node that does not come up, or a loop that stops advancing
for ``--stall-timeout`` seconds, ends the run with a clear error and exit code 1.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from dz_control.errors import RunError
from dz_control.loop import DirectSpinner, hot_subscriptions
from dz_control.metrics import summarize
from dz_control.scenario import load_scenario, scenario_path
from dz_plant.errors import ParameterError

__all__ = ['RunResult', 'main', 'run_scenario', 'select_controller', 'write_json_atomic']

SUMMARY_KEYS = ('tracking_rmse', 'max_error', 'control_rmse', 'tv_command', 'late', 'rejected')


@dataclass
class RunResult:
    """What a closed-loop run produced.

    Attributes:
        scenario: Scenario name or file.
        summary: Figures (SI units): the :data:`SUMMARY_KEYS` and more.
        steps: Samples integrated by the plant.
        wall_s: Wall-clock duration of the loop (s).
        out_dir: Where the outputs (summary, bag) went, if anywhere.
        samples: The collected per-sample analysis signals.
    """

    scenario: str
    summary: dict[str, Any]
    steps: int
    wall_s: float
    out_dir: Path | None = None
    samples: dict[str, list[float]] = field(default_factory=dict)


def write_json_atomic(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as JSON to ``path`` atomically (temporary file in the same dir + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', dir=path.parent)
    try:
        with os.fdopen(fd, 'w') as f:
            json.dump(data, f, indent=2, sort_keys=True, allow_nan=True)
            f.write('\n')
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def select_controller(ctrl: dict[str, Any], name: str) -> None:
    """Switch a controller section to ``name``.

    The file's ``gains.*`` belong to the file's controller. When the new controller has another
    gain set (PDDZ -> PD) they are dropped, so it runs with its own printed gains unless
    ``--set`` gives others; when it shares the gain set (AFRC -> ARC, the paper's "same
    parameters where they have the same meaning") they are kept.
    """
    from dz_control.controllers import controller_class
    old = ctrl.get('controller', 'afrc')
    if old != name and controller_class(old).params_type is not controller_class(name).params_type:
        for key in [k for k in ctrl if k.startswith('gains.')]:
            del ctrl[key]
    ctrl['controller'] = name


def _apply_overrides(sections: dict[str, dict[str, Any]], args: argparse.Namespace) -> None:
    plant = sections.setdefault('plant', {})
    ctrl = sections.setdefault('controller', {})
    run = sections.setdefault('run', {})
    if args.duration is not None:
        run['duration_s'] = args.duration
    if args.clock_mode is not None:
        plant['clock_mode'] = args.clock_mode
    if args.controller is not None:
        select_controller(ctrl, args.controller)
    if args.inverse is not None:
        ctrl['inverse'] = args.inverse
    for item in args.set or []:
        key, sep, raw = item.partition('=')
        node, dot, name = key.partition('.')
        if not sep or not dot or node not in ('plant', 'controller', 'run'):
            raise ParameterError(f'--set expects NODE.PARAM=VALUE with NODE plant|controller|run, '
                                 f'got {item!r}')
        import yaml
        sections.setdefault(node, {})[name] = yaml.safe_load(raw)
    duration = run.get('duration_s', 10.0)
    if not isinstance(duration, (int, float)) or not (math.isfinite(duration) and duration > 0):
        raise ParameterError(f'run.duration_s must be > 0, got {duration!r}')
    run['duration_s'] = float(duration)
    plant['duration_s'] = float(duration)


def run_scenario(scenario: str, sections: dict[str, dict[str, Any]], *,
                 stall_timeout_s: float = 10.0, startup_timeout_s: float = 20.0,
                 out_dir: Path | None = None) -> RunResult:
    """Run plant + controller through ROS 2 in this process until ``run.duration_s``.

    Raises:
        ParameterError: invalid parameters (checked before any node starts).
        RunError: a node did not come up or the loop stopped advancing.
    """
    from dz_control.config import build_control_law
    from dz_plant.config import build_plant
    # Validate both sections offline first, so bad parameters fail before any DDS traffic.
    plant_cfg, _ = build_plant(sections['plant'])
    build_control_law(sections.get('controller', {}))

    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from dz_control.controller_node import ControllerNode
    from dz_plant.plant_node import STATE_QOS, PlantNode

    duration = sections['run']['duration_s']
    context = Context()
    rclpy.init(context=context, args=[])
    nodes: list[Any] = []
    samples: dict[str, list[float]] = {}
    stamps: list[int] = []
    try:
        plant = PlantNode(parameter_overrides=sections['plant'], context=context)
        nodes.append(plant)
        controller = ControllerNode(parameter_overrides=sections.get('controller', {}),
                                    context=context)
        nodes.append(controller)
        collector = Node('run_collector', context=context)
        nodes.append(collector)

        def on_analysis(msg: JointState) -> None:
            stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            for name, value in zip(msg.name, msg.position):
                samples.setdefault(name, []).append(value)

        collector.create_subscription(JointState, 'controller/analysis', on_analysis, STATE_QOS)
        executor = SingleThreadedExecutor(context=context)
        for node in nodes:
            executor.add_node(node)

        spinner = DirectSpinner(executor, hot_subscriptions(
            nodes, ('joint_states', 'drive/command', 'controller/analysis')))
        t_start = time.monotonic()
        progress = {'t': t_start, 'step': -1}

        def check() -> None:
            now = time.monotonic()
            step = plant.sim.step_index
            if step != progress['step']:
                progress.update(t=now, step=step)
            elif step <= 0 and now - t_start > startup_timeout_s:
                raise RunError(f'the loop did not start within {startup_timeout_s} s: the '
                               'controller never answered the first state (discovery failed?)')
            elif step > 0 and now - progress['t'] > stall_timeout_s:
                raise RunError(f'the loop stalled at step {step} (t = {plant.sim.t:.4f} s): no '
                               f'progress for {stall_timeout_s} s')

        spinner.spin_until(plant.finished.done, check)
        wall = time.monotonic() - t_start
        if plant.error:
            raise RunError(f'plant: {plant.error}')
        steps = plant.sim.step_index
        # Drain the analysis messages still in flight for the last samples.
        drain_until = time.monotonic() + 2.0
        spinner.spin_until(lambda: len(stamps) >= steps or time.monotonic() > drain_until)
        counters = plant.counters()
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)

    # Keep samples 0..N-1 (the controller also answers the final state, which is not applied).
    n_ns = round(duration * 1e9)
    keep = [i for i, s in enumerate(stamps) if s < n_ns]
    trimmed = {k: [v[i] for i in keep] for k, v in samples.items()}
    dt = 1.0 / plant_cfg.rate_hz
    summary: dict[str, Any] = summarize(trimmed.get('error', []), trimmed.get('effort_desired', []),
                                        trimmed.get('voltage', []), dt)
    summary.update({
        'late': counters['late'] + counters['missed'] if plant_cfg.clock_mode == 'realtime'
        else counters['stale'],
        'rejected': counters['rejected'], 'samples': len(keep), 'steps': steps,
        'duration_s': duration, 'wall_s': wall, 'steps_per_s': steps / wall if wall else math.nan,
        'clock_mode': plant_cfg.clock_mode,
        'controller': sections.get('controller', {}).get('controller', 'afrc'),
        'inverse': sections.get('controller', {}).get('inverse', 'smooth'),
    })
    return RunResult(scenario=scenario, summary=summary, steps=steps, wall_s=wall,
                     out_dir=out_dir, samples=trimmed)


def format_summary(result: RunResult) -> str:
    """A small aligned table of the summary."""
    s = result.summary
    rows = [
        ('scenario', result.scenario),
        ('controller + inverse', f'{s["controller"]} + {s["inverse"]}'),
        ('clock mode', s['clock_mode']),
        ('sim time (s)', f'{s["duration_s"]:g} ({s["steps"]} steps, {s["wall_s"]:.2f} s wall, '
                         f'{s["steps_per_s"]:.0f} steps/s)'),
        ('tracking RMSE', f'{s["tracking_rmse"]:.4e}'),
        ('max |error|', f'{s["max_error"]:.4e}'),
        ('final |error|', f'{s["final_error"]:.4e}'),
        ('control RMSE (u)', f'{s["control_rmse"]:.4e}'),
        ('command TV (V)', f'{s["tv_command"]:.4e}'),
        ('chattering (1/s)', f'{s["chattering"]:.1f}'),
        ('late', str(s['late'])),
        ('rejected', str(s['rejected'])),
    ]
    width = max(len(r[0]) for r in rows)
    return '\n'.join(f'{k:<{width}}  {v}' for k, v in rows)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='dz-run', description=__doc__.split('\n\n')[0])
    p.add_argument('scenario', nargs='?', default='pmsm',
                   help='scenario name in config/ (pmsm, cart_pendulum, furuta, delay_example_1, '
                        'delay_example_2) or a parameter file path')
    p.add_argument('--duration', type=float, help='sim time to run (s); overrides run.duration_s')
    p.add_argument('--clock-mode', choices=('realtime', 'lockstep'))
    p.add_argument('--controller', help='pd_gravity | pddz | backstepping | arc | afrc')
    p.add_argument('--inverse', help='none | nonsmooth | smooth')
    p.add_argument('--set', action='append', metavar='NODE.PARAM=VALUE',
                   help='override any parameter, e.g. --set controller.k_dz=200 (repeatable)')
    p.add_argument('--json', metavar='PATH', help='write the summary as JSON (atomically)')
    p.add_argument('--out', metavar='DIR', help='output directory (default bags/<scenario>-<UTC>)')
    p.add_argument('--no-record', action='store_true', help='do not write a run directory')
    p.add_argument('--stall-timeout', type=float, default=10.0,
                   help='fail when the loop makes no progress for this long (s)')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``dz-run``. Returns 0 on success, 1 on a run error, 2 on bad parameters."""
    args = _parser().parse_args(argv)
    try:
        sections = load_scenario(args.scenario)
        _apply_overrides(sections, args)
        name = Path(args.scenario).stem if scenario_path(args.scenario).exists() else args.scenario
        out_dir = None
        if not args.no_record:
            stamp = datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')
            out_dir = Path(args.out) if args.out else Path('bags') / f'{name}-{stamp}'
        result = run_scenario(name, sections, stall_timeout_s=args.stall_timeout,
                              out_dir=out_dir)
    except ParameterError as err:
        print(f'dz-run: invalid parameter: {err}', file=sys.stderr)
        return 2
    except RunError as err:
        print(f'dz-run: run failed: {err}', file=sys.stderr)
        return 1
    print(format_summary(result))
    summary = {k: result.summary[k] for k in result.summary}
    if result.out_dir is not None:
        write_json_atomic(result.out_dir / 'summary.json', summary)
        print(f'outputs: {result.out_dir}/ (summary.json)')
    if args.json:
        write_json_atomic(args.json, summary)
        print(f'summary JSON: {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
