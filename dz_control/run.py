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
import copy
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

from dz_control.errors import DzControlError, RunError
from dz_control.loop import DirectSpinner, hot_subscriptions
from dz_control.metrics import summarize
from dz_control.scenario import (apply_overrides, load_scenario, scenario_path,
                                 select_controller)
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


def _apply_overrides(sections: dict[str, dict[str, Any]], args: argparse.Namespace) -> None:
    plant = sections.setdefault('plant', {})
    run = sections.setdefault('run', {})
    if args.duration is not None:
        run['duration_s'] = args.duration
    apply_overrides(sections, controller=args.controller, inverse=args.inverse,
                    clock_mode=args.clock_mode, sets=args.set or [])
    duration = run.get('duration_s', 10.0)
    if not isinstance(duration, (int, float)) or not (math.isfinite(duration) and duration > 0):
        raise ParameterError(f'run.duration_s must be > 0, got {duration!r}')
    run['duration_s'] = float(duration)
    plant['duration_s'] = float(duration)


def _write_params_file(path: Path, sections: dict[str, dict[str, Any]]) -> None:
    import yaml
    data = {node: {'ros__parameters': dict(values)} for node, values in sections.items()
            if node in ('plant', 'controller')}
    path.write_text(yaml.safe_dump(data, sort_keys=False))


class _ProcessLoop:
    """Plant and controller as two processes (``python -m`` of their executables)."""

    def __init__(self, sections: dict[str, dict[str, Any]], workdir: Path) -> None:
        import subprocess
        params = workdir / 'run_params.yaml'
        _write_params_file(params, sections)
        self._logs = {name: open(workdir / f'{name}.log', 'w+') for name in ('plant', 'controller')}
        self.procs = {
            name: subprocess.Popen(
                [sys.executable, '-m', module, '--ros-args', '--params-file', str(params)],
                stdout=self._logs[name], stderr=subprocess.STDOUT)
            for name, module in (('controller', 'dz_control.controller_node'),
                                 ('plant', 'dz_plant.plant_node'))}

    def log_tail(self, name: str, lines: int = 5) -> str:
        f = self._logs[name]
        f.flush()
        f.seek(0)
        return ' | '.join(f.read().strip().splitlines()[-lines:])

    def close(self) -> None:
        import signal
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in self.procs.values():
            try:
                proc.wait(timeout=5.0)
            except Exception:  # noqa: BLE001 - last resort on a hung child
                proc.kill()
                proc.wait()
        for f in self._logs.values():
            f.close()


def _parse_diagnostics(msg: Any) -> dict[str, str]:
    for status in msg.status:
        if status.name.endswith('servo drive'):
            return {kv.key: kv.value for kv in status.values}
    return {}


def run_scenario(scenario: str, sections: dict[str, dict[str, Any]], *,
                 stall_timeout_s: float = 10.0, startup_timeout_s: float = 20.0,
                 out_dir: Path | None = None, processes: bool | None = None,
                 record: bool = False, param_files: Sequence[Path] = ()) -> RunResult:
    """Run plant + controller through ROS 2 until ``run.duration_s`` of sim time.

    Args:
        scenario: Name for the summary.
        sections: Flat parameters per node (``plant``, ``controller``, ``run``).
        stall_timeout_s: Fail when no sample advances for this long (s).
        startup_timeout_s: Fail when the loop has not started after this long (s).
        out_dir: Where the outputs go; with ``record`` the bag is this directory.
        record: Record the run with the :class:`~dz_control.record_node.Recorder` (MCAP).
        param_files: Parameter files to embed in the bag (the effective parameters of the run
            are always embedded as ``run_params.yaml``).
        processes: Run plant and controller as separate processes. Default: in lockstep one
            process (a callback ping-pong, fastest), in realtime two processes, because one
            interpreter's GIL shared by the 2 kHz tick thread and the controller makes ticks late
            (measured: 1,564 of 2,000 ticks/s in one process).

    Raises:
        ParameterError: invalid parameters (checked before any node starts).
        RunError: a node did not come up, died, or the loop stopped advancing.
    """
    from dz_control.config import build_control_law
    from dz_plant.config import build_plant
    # Validate both sections offline first, so bad parameters fail before any DDS traffic.
    plant_cfg, _ = build_plant(sections['plant'])
    build_control_law(sections.get('controller', {}))
    if processes is None:
        processes = plant_cfg.clock_mode == 'realtime'

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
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
    diagnostics: dict[str, str] = {}
    loop: _ProcessLoop | None = None
    recording: dict[str, Any] | None = None
    workdir = Path(tempfile.mkdtemp(prefix='dz-run-'))
    try:
        collector = Node('run_collector', context=context)
        nodes.append(collector)

        def on_analysis(msg: JointState) -> None:
            stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            for name, value in zip(msg.name, msg.position):
                samples.setdefault(name, []).append(value)

        def on_diagnostics(msg: DiagnosticArray) -> None:
            diagnostics.update(_parse_diagnostics(msg))

        collector.create_subscription(JointState, 'controller/analysis', on_analysis, STATE_QOS)
        collector.create_subscription(DiagnosticArray, 'diagnostics', on_diagnostics, 100)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(collector)
        recorder = None
        plant_params = dict(sections['plant'])
        if record:
            if out_dir is None:
                raise ParameterError('recording needs an output directory')
            from dz_control.record_node import Recorder
            effective = workdir / 'run_params.yaml'
            _write_params_file(effective, sections)
            recorder = Recorder(context=context, parameter_overrides={
                'output_dir': str(out_dir.parent), 'bag_name': out_dir.name,
                'param_files': [str(effective)] + [str(p) for p in param_files]})
            nodes.append(recorder)
            executor.add_node(recorder)
            # Controller and recorder both subscribe joint_states: the plant waits for both, so
            # the bag holds state 0.
            plant_params['min_subscribers'] = 2
        plant: PlantNode | None = None
        if processes:
            loop = _ProcessLoop({**sections, 'plant': plant_params}, workdir)
        else:
            controller_node = ControllerNode(
                parameter_overrides=sections.get('controller', {}), context=context)
            nodes.append(controller_node)
            executor.add_node(controller_node)
        if recorder is not None:
            # The controller's publishers must be matched before the first command is sent.
            deadline = time.monotonic() + startup_timeout_s
            while not recorder.all_matched(['drive/command', 'controller/analysis']):
                if time.monotonic() > deadline:
                    raise RunError('the recorder never matched the controller\'s topics')
                executor.spin_once(timeout_sec=0.01)
        if not processes:
            plant = PlantNode(parameter_overrides=plant_params, context=context)
            nodes.append(plant)
            executor.add_node(plant)
        spinner = DirectSpinner(executor, hot_subscriptions(
            nodes, ('joint_states', 'drive/command', 'controller/analysis')))

        def progress_now() -> int:
            return plant.sim.step_index if plant is not None else len(stamps)

        def finished() -> bool:
            if plant is not None:
                return plant.finished.done()
            assert loop is not None
            return loop.procs['plant'].poll() is not None

        t_start = time.monotonic()
        progress = {'t': t_start, 'step': -1}

        def check() -> None:
            now = time.monotonic()
            if loop is not None:
                for name, proc in loop.procs.items():
                    if proc.poll() not in (None, 0):
                        raise RunError(f'{name} exited with code {proc.returncode}: '
                                       f'{loop.log_tail(name)}')
            step = progress_now()
            if step != progress['step']:
                progress.update(t=now, step=step)
            elif step <= 0 and now - t_start > startup_timeout_s:
                raise RunError(f'the loop did not start within {startup_timeout_s} s: the '
                               'controller never answered the first state (discovery failed?)')
            elif step > 0 and now - progress['t'] > stall_timeout_s:
                raise RunError(f'the loop stalled at sample {step}: no progress for '
                               f'{stall_timeout_s} s')

        spinner.spin_until(finished, check)
        wall = time.monotonic() - t_start
        if plant is not None:
            if plant.error:
                raise RunError(f'plant: {plant.error}')
            steps = plant.sim.step_index
            counters = plant.counters()
        else:
            assert loop is not None
            code = loop.procs['plant'].returncode
            if code != 0:
                raise RunError(f'plant exited with code {code}: {loop.log_tail("plant")}')
            steps = round(duration * plant_cfg.rate_hz)
            # The plant publishes a final diagnostics message on finishing.
            drain = time.monotonic() + 2.0
            spinner.spin_until(lambda: diagnostics.get('final') == 'True'
                               or time.monotonic() > drain)
            counters = {k: int(diagnostics.get(v, -1)) for k, v in (
                ('rejected', 'rejected_commands'), ('stale', 'stale_commands'),
                ('late', 'late_ticks'), ('missed', 'missed_commands'))}
        # Drain the analysis messages still in flight for the last samples.
        drain_until = time.monotonic() + 2.0
        spinner.spin_until(lambda: len(stamps) >= steps or time.monotonic() > drain_until)
        if recorder is not None:
            # The last state and command may still be in flight to the recorder: wait for them
            # (the plant publishes states 0..N, the controller answers 0..N-1 and N).
            want = {'/joint_states': steps + 1, '/drive/command': steps}
            drain_until = time.monotonic() + 2.0
            spinner.spin_until(lambda: all(recorder.received.get(t, 0) >= n
                                           for t, n in want.items())
                               or time.monotonic() > drain_until)
            if loop is not None:
                loop.close()  # the controller process is still up: stop it before closing
            recording = recorder.close()
    finally:
        if loop is not None:
            loop.close()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        import shutil
        shutil.rmtree(workdir, ignore_errors=True)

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
    if recording is not None:
        summary['bag'] = recording['bag']
        summary['recorded'] = {t: v['received'] for t, v in recording['topics'].items()}
        summary['recording_loss'] = recording['sequence_gaps'] + recording['stamp_gaps']
    return RunResult(scenario=scenario, summary=summary, steps=steps, wall_s=wall,
                     out_dir=out_dir, samples=trimmed)


def identify_deadzone(sections: dict[str, dict[str, Any]], output: Path, *,
                      timeout_s: float = 300.0) -> Any:
    """Commissioning: blocked-rotor sweep of the scenario's plant with the identification node.

    Runs the plant (lockstep, so the sweep is exact and fast) and the identification node in
    one process, writes the parameter file ``output`` and returns the
    :class:`~dz_control.identification.DeadZoneFit`.

    Raises:
        RunError: the identification failed or did not finish in ``timeout_s`` (wall).
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from dz_control.identify_node import IdentifyNode
    from dz_plant.plant_node import PlantNode

    plant_params = dict(sections['plant'], clock_mode='lockstep', duration_s=0.0)
    identify_params = dict(sections.get('identify', {}), output=str(output))
    context = Context()
    rclpy.init(context=context, args=[])
    nodes: list[Any] = []
    try:
        nodes.append(IdentifyNode(parameter_overrides=identify_params, context=context))
        nodes.append(PlantNode(parameter_overrides=plant_params, context=context))
        identify, plant = nodes
        executor = SingleThreadedExecutor(context=context)
        for node in nodes:
            executor.add_node(node)
        spinner = DirectSpinner(executor, hot_subscriptions(nodes, ('joint_states',
                                                                    'drive/command')))
        deadline = time.monotonic() + timeout_s

        def check() -> None:
            if time.monotonic() > deadline:
                raise RunError(f'identification did not finish within {timeout_s} s')
            if plant.error:
                raise RunError(f'plant: {plant.error}')

        spinner.spin_until(identify.finished.done, check)
        if not identify.finished.result() or identify.fit is None:
            raise RunError(f'identification failed: {identify.error}')
        return identify.fit
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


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
    p.add_argument('--identify', action='store_true',
                   help='commission first: identify the dead-zone on the blocked rotor, then run '
                        'with the identified estimates (and once with the configured ones)')
    p.add_argument('--stall-timeout', type=float, default=10.0,
                   help='fail when the loop makes no progress for this long (s)')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``dz-run``. Returns 0 on success, 1 on a run error, 2 on bad parameters.

    ``dz-run reproduce ...`` and ``dz-run sweep ...`` dispatch to the reproduction report
    (:mod:`dz_control.reproduce`) and the Monte Carlo sweep (:func:`dz_control.batch.main_sweep`).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ['reproduce']:
        from dz_control.reproduce import main as reproduce_main
        return reproduce_main(argv[1:])
    if argv[:1] == ['sweep']:
        from dz_control.batch import main_sweep
        return main_sweep(argv[1:])
    args = _parser().parse_args(argv)
    try:
        sections = load_scenario(args.scenario)
        _apply_overrides(sections, args)
        name = Path(args.scenario).stem if scenario_path(args.scenario).exists() else args.scenario
        out_dir = None
        if not args.no_record:
            stamp = datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')
            out_dir = Path(args.out) if args.out else Path('bags') / f'{name}-{stamp}'
        identified = None
        if args.identify:
            # Written beside, not into, the run directory: the bag writer creates that one.
            params_file = Path(tempfile.mkdtemp(prefix='dz-id-')) / 'identified_deadzone.yaml'
            fit = identify_deadzone(sections, params_file)
            print(f'identified dead-zone ({params_file}):')
            for key in ('m_p', 'b_p', 'm_n', 'b_n'):
                low, high = fit.ci[key]
                print(f'  {key} = {getattr(fit, key):.6g}  95% CI [{low:.6g}, {high:.6g}]  '
                      f'(configured {sections["controller"].get(f"deadzone.{key}")})')
            # The same run with the configured (true) estimates, for comparison.
            truth = run_scenario(name, copy.deepcopy(sections), stall_timeout_s=args.stall_timeout)
            identified = {'configured': {k: truth.summary[k] for k in SUMMARY_KEYS},
                          'fit': {k: getattr(fit, k) for k in ('m_p', 'b_p', 'm_n', 'b_n')},
                          'ci': {k: list(v) for k, v in fit.ci.items()},
                          'r_squared': fit.r_squared, 'parameter_file': str(params_file)}
            sections['controller'].update(
                load_scenario(params_file)['controller'])
            param_files = [scenario_path(args.scenario), params_file]
        else:
            param_files = [scenario_path(args.scenario)]
        result = run_scenario(name, sections, stall_timeout_s=args.stall_timeout,
                              out_dir=out_dir, record=out_dir is not None,
                              param_files=param_files)
        if identified is not None:
            if out_dir is not None:
                import shutil
                shutil.copy2(params_file, out_dir / params_file.name)
                identified['parameter_file'] = str(out_dir / params_file.name)
            result.summary['identification'] = identified
    except ParameterError as err:
        print(f'dz-run: invalid parameter: {err}', file=sys.stderr)
        return 2
    except RunError as err:
        print(f'dz-run: run failed: {err}', file=sys.stderr)
        return 1
    except (DzControlError, OSError) as err:  # BagError, IdentificationError, disk errors
        print(f'dz-run: {type(err).__name__}: {err}', file=sys.stderr)
        return 1
    print(format_summary(result))
    if 'identification' in result.summary:
        conf = result.summary['identification']['configured']
        print('tracking with configured estimates: RMSE '
              f'{conf["tracking_rmse"]:.4e}, max {conf["max_error"]:.4e}; with identified '
              f'estimates (above): RMSE {result.summary["tracking_rmse"]:.4e}')
    summary = {k: result.summary[k] for k in result.summary}
    if result.out_dir is not None:
        write_json_atomic(result.out_dir / 'summary.json', summary)
        print(f'outputs: {result.out_dir}/ (rosbag2 MCAP bag + summary.json); analyze with '
              f'dz-analyze {result.out_dir}')
    if args.json:
        write_json_atomic(args.json, summary)
        print(f'summary JSON: {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
