"""Node composition for ``dz-run``: plant + controller (+ recorder) closed loops, commissioning.

:func:`run_scenario` starts the plant and controller nodes in this process on one executor (or, in
realtime, as two processes), runs for the scenario's ``run.duration_s`` of sim time and returns
the collected analysis signals and the summary figures. One process with one executor: in
lockstep the loop is a ping-pong of callbacks, and keeping both nodes in one process removes a
process hop without changing what crosses DDS (the messages still go through the middleware, so
a bag and the timing are those of the real interfaces). A run never hangs: a node that does not
come up, or a loop that stops advancing for ``stall_timeout_s`` seconds, raises
:class:`~dz_control.errors.RunError`.

:func:`~dz_control.ros.commission.identify_deadzone` (the commissioning sweep) is beside it.
"""
from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.signals import SignalHandlerOptions
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from dz_control.config import build_control_law
from dz_control.errors import RunError
from dz_control.realtime import MIN_ON_TIME_RATIO, realtime_summary
from dz_control.ros.axes import axis_node_args
from dz_control.ros.controller_node import ControllerNode
from dz_control.ros.domain import check_domain
from dz_control.ros.processes import (
    ProcessLoop,
    cpu_now,
    int_or,
    reset_when_streaming,
    rss_now,
    run_wall_s,
    stop_processes,
    use_loop_link,
    write_params_file,
)
from dz_control.ros.record_node import DEFAULT_TOPICS, Recorder
from dz_control.ros.ring_feed import RING_TOPICS, RingFeed, use_rings
from dz_control.ros.run_end import track_locks, wind_down
from dz_control.ros.spinner import REALTIME_NAP_S, DirectSpinner, hot_subscriptions
from dz_control.runsummary import locked_intervals, tracking_figures
from dz_plant.config import build_plant
from dz_plant.errors import (
    EXIT_FAULT,
    DriveFault,
    DzServoError,
    ParameterError,
    RealtimeNotHeld,
)
from dz_plant.limits import check_magnitudes
from dz_plant.ros.cdr import JointStateLayout
from dz_plant.ros.executable import frees_ros, release_context
from dz_plant.ros.plant_node import PlantNode
from dz_plant.ros.qos import STATE_QOS, stamp_to_ns
from dz_plant.rt import last_cpu, pin_threads
from dz_plant.signals import signals_deferred, stop_error

__all__ = ['SUMMARY_KEYS', 'RunResult', 'parse_diagnostics',
           'run_scenario', 'stop_processes', 'write_params_file']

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
        failure: Why the run failed although it produced a summary and a bag: a
            :class:`~dz_plant.errors.DriveFault` (exit 4) or
            :class:`~dz_plant.errors.RealtimeNotHeld` (exit 5); ``None`` when it held.
    """

    scenario: str
    summary: dict[str, Any]
    steps: int
    wall_s: float
    out_dir: Path | None = None
    samples: dict[str, list[float]] = field(default_factory=dict)
    failure: DzServoError | None = None


def parse_diagnostics(msg: Any, kind: str = 'servo drive') -> dict[str, str]:
    """The key-value pairs of the plant's ``servo drive`` status (or of another ``kind``,
    e.g. ``controller``) in a DiagnosticArray."""
    for status in msg.status:
        if status.name.endswith(kind):
            return {kv.key: kv.value for kv in status.values}
    return {}


def _columns(rows: list[tuple[float, ...]], names: Sequence[str],
             samples: dict[str, list[float]]) -> None:
    """Append the collected ``rows`` (one tuple of values a sample, in ``names`` order) to the
    per-signal columns of ``samples``, then clear them."""
    for name, column in zip(names, zip(*rows)):
        samples.setdefault(name, []).extend(column)
    rows.clear()


@frees_ros
def run_scenario(scenario: str, sections: dict[str, dict[str, Any]], *,
                 stall_timeout_s: float = 10.0, startup_timeout_s: float = 20.0,
                 out_dir: Path | None = None, processes: bool | None = None,
                 record: bool = False, param_files: Sequence[Path] = (),
                 namespace: str = '', taps: Any = None) -> RunResult:
    """Run plant + controller through ROS 2 until ``run.duration_s`` of sim time.

    Args:
        scenario: Name for the summary.
        sections: Flat parameters per node (``plant``, ``controller``, ``run``).
        stall_timeout_s: Fail when no sample advances for this long (s).
        startup_timeout_s: Fail when the loop has not started after this long (s).
        out_dir: Where the outputs go; with ``record`` the bag is this directory.
        record: Record the run with the :class:`~dz_control.ros.record_node.Recorder` (MCAP).
        param_files: Parameter files to embed in the bag (the effective parameters of the run
            are always embedded as ``run_params.yaml``).
        processes: Run plant and controller as separate processes. Default: in lockstep one
            process (a callback ping-pong, fastest), in realtime two processes, because one
            interpreter's GIL shared by the 2 kHz tick thread and the controller makes ticks late
            (measured: 1,564 of 2,000 ticks/s in one process).
        namespace: The axis's namespace (``axis1``; ``''`` the root): every node of the run is
            in it, its topics under ``/<ns>/`` and its clock ``/<ns>/clock``
            (:mod:`dz_control.ros.axes`); the domain check looks in it only.
        taps: The live view's in-process slots (:class:`~dz_control.ros.live.tap.LiveTaps`,
            ``dz-run --live``): attached to the nodes of this process, or told they are
            processes of their own.

    Raises:
        ParameterError: invalid parameters (checked before any node starts).
        RunError: a node did not come up, died, or the loop stopped advancing.
    """
    # Validate both sections offline first, so bad parameters fail before any DDS traffic.
    plant_cfg, _ = build_plant(sections['plant'])
    realtime = plant_cfg.clock_mode == 'realtime'
    controller_params = dict(sections.get('controller', {}), clock_mode=plant_cfg.clock_mode,
                             joint_prefix=plant_cfg.joint_prefix)
    build_control_law(controller_params)
    check_magnitudes(sections['plant'])  # |x| <= 1e9 and finite, as the nodes check
    check_magnitudes(controller_params)
    # Lockstep: the controller and the recorder run on the plant's /clock (the plant stamps
    # from its simulator: dz_plant.ros.plant_node, "Time"); realtime stays on wall time. Set
    # after the checks above, which know the controller's schema only.
    controller_params['use_sim_time'] = not realtime
    if processes is None:
        processes = realtime
    plant_params = dict(sections['plant'])
    # The drive obeys this run's controller by name (dz_plant/ros/commander.py), not whoever
    # answers first, unless the parameters name another commander.
    plant_params['commander'] = plant_params.get('commander') or 'controller'
    rt_cpu = None
    mask: set[int] | None = None   # this process's CPUs before the realtime run pinned it
    if realtime:
        # The measured design (dz_plant/rt.py): plant and controller on one CPU, dz-run and
        # its recorder on the others; the plant streams from its start and dz-run makes
        # sample 0 with plant/reset once everything is connected.
        rt_cpu = int(plant_cfg.values['cpu'])
        rt_cpu = last_cpu() if rt_cpu == -1 else rt_cpu
        plant_params.update(wait_for_reset=True, wait_for_commander=False, cpu=rt_cpu)
        if int(controller_params.get('cpu', -1)) == -1:
            controller_params['cpu'] = rt_cpu  # the plant's CPU, unless the user chose one
    # Realtime processes write the hot topics to rings this process reads (ring_feed.py):
    # dz-run is then no DDS reader of them, and the loop's CPU makes no delivery to it.
    rings = processes and realtime and use_rings(sections['run'])
    # Realtime plant and controller hand states and commands over private pipes (one wake-up
    # each way; dz_plant/loop_link.py), and publish them on DDS for everyone else.
    link = bool(processes and realtime and use_loop_link(sections['run']))
    feed: RingFeed | None = None   # made in the try below, which removes it in any case
    duration = sections['run']['duration_s']
    axis = axis_node_args(namespace)  # namespace= and the /clock remap, for every node
    context = Context()
    # No rclpy signal handler: SIGINT and SIGTERM are exceptions (dz_plant.signals) caught
    # below: the loop stops, the processes are stopped, the bag is closed and what was measured
    # so far is summarized, marked interrupted (rclpy's handler would shut the context down
    # under the loop instead).
    rclpy.init(context=context, args=[], signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[Any] = []
    samples: dict[str, list[float]] = {}
    # One tuple a sample, made columns at the end: appending each value to its column cost
    # ~2 us a step in lockstep (12 signals).
    rows: list[tuple[float, ...]] = []
    names: list[str] = []             # the analysis signals' names, in message order
    stamps: list[int] = []
    diagnostics: dict[str, str] = {}
    controller_diag: dict[str, str] = {}
    # (step, locked) as the plant's lock state was seen: exact in one process (the service
    # call), from the 1 Hz diagnostics with the plant in its own process.
    lock_events: list[tuple[int, bool]] = []
    # Realtime: analysis before the plant's reset is not part of the run (its stamps go back).
    epoch = {'waiting': realtime, 'last': -1, 'seen': 0}
    loop: ProcessLoop | None = None
    recording: dict[str, Any] | None = None
    recorder: Recorder | None = None
    plant: PlantNode | None = None
    controller_node: ControllerNode | None = None
    spinner: DirectSpinner | None = None
    stopped: DzServoError | None = None   # Interrupted (130) / Terminated (143)
    t_start = time.monotonic()
    cpu0: dict[str, float | None] = {}
    cpu_last: dict[str, float | None] = {}
    rss_early: dict[str, float] = {}
    rss_late: dict[str, float] = {}
    workdir = Path(tempfile.mkdtemp(prefix='dz-run-'))
    fold: Callable[[], None] | None = None   # reads the analysis kept in one process
    try:
        if rings:
            feed = RingFeed()
            plant_params.update(feed.parameters()['plant'])
            controller_params.update(feed.parameters()['controller'])
        try:
            collector = Node('run_collector', context=context, **axis)
            # Another plant or controller on the domain (in this namespace): exit 2.
            check_domain(collector)
            nodes.append(collector)

            layout: list[JointStateLayout] = []

            def on_analysis(data: bytes) -> None:
                # Raw CDR read through the stream's layout (dz_plant.ros.cdr): deserializing the
                # dozen-name message cost about 30 us per sample.
                if epoch['waiting']:
                    epoch['seen'] += 1
                    stamp = JointStateLayout.stamp_ns(data)
                    if epoch['last'] < 0 or stamp >= epoch['last'] or not epoch.get('reset'):
                        epoch['last'] = stamp
                        return
                    epoch['waiting'] = False
                if layout and layout[0].matches(data):
                    stamps.append(layout[0].stamp_ns(data))
                    rows.append(layout[0].values(data)[0])
                else:
                    msg = JointStateLayout.decode(data)
                    _columns(rows, names, samples)  # the rows so far, under the old names
                    layout[:] = [JointStateLayout(msg.name, len(msg.position))]
                    names[:] = list(msg.name)
                    stamps.append(stamp_to_ns(msg.header.stamp))
                    rows.append(tuple(msg.position))

            raw_analysis: list[bytes] = []

            def fold_analysis() -> None:
                """Read the kept analysis bytes as :func:`on_analysis` would, at once."""
                if not raw_analysis:
                    return
                on_analysis(raw_analysis[0])
                rest = raw_analysis[1:]
                many = layout[0].positions_many(rest) if layout and rest else None
                if many is None:
                    for data in rest:
                        on_analysis(data)
                else:
                    stamps.extend(many[0].tolist())
                    rows.extend(map(tuple, many[1].tolist()))
                raw_analysis.clear()

            fold = fold_analysis

            def on_diagnostics(msg: DiagnosticArray) -> None:
                plant_diag = parse_diagnostics(msg)
                diagnostics.update(plant_diag)
                controller_diag.update(parse_diagnostics(msg, 'controller'))
                if loop is not None and 'rotor_locked' in plant_diag and (
                        not realtime or epoch.get('reset')):
                    lock_events.append((int_or(plant_diag.get('step'), 0),
                                        plant_diag['rotor_locked'] == 'true'))

            if feed is not None:
                feed.feed('controller/analysis', lambda _seq, _t, data: on_analysis(data))
            elif processes:  # in one process the controller hands the bytes over directly
                collector.create_subscription(JointState, 'controller/analysis', on_analysis,
                                              STATE_QOS, raw=True)
            collector.create_subscription(DiagnosticArray, 'diagnostics', on_diagnostics, 100)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(collector)
            if record:
                if out_dir is None:
                    raise ParameterError('recording needs an output directory')
                effective = workdir / 'run_params.yaml'
                write_params_file(effective, sections)
                recorder = Recorder(context=context, **axis, parameter_overrides={
                    'output_dir': str(out_dir.parent), 'bag_name': out_dir.name,
                    'param_files': [str(effective)] + [str(p) for p in param_files],
                    'record_from_reset': realtime, 'use_sim_time': not realtime,
                    'topics': [t for t in DEFAULT_TOPICS
                               if feed is None or t not in RING_TOPICS]})
                if feed is not None:
                    for topic, (msgtype, _, _) in RING_TOPICS.items():
                        feed.feed(topic, recorder.add_fed_topic(topic, msgtype))
                nodes.append(recorder)
                executor.add_node(recorder)
                # Controller and recorder both subscribe joint_states: the plant waits for both, so
                # the bag holds state 0.
                plant_params['min_subscribers'] = 2
            if processes:
                loop = ProcessLoop({**sections, 'plant': plant_params,
                                     'controller': controller_params}, workdir, namespace,
                                   link=link)
            else:
                controller_node = ControllerNode(
                    **axis, parameter_overrides=controller_params, context=context)
                # In one process the bytes are kept and read after the run (fold_analysis):
                # reading each in the loop cost about 4 us a step.
                controller_node.analysis_sink = raw_analysis.append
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
                plant = PlantNode(**axis, parameter_overrides=plant_params, context=context)
                track_locks(plant, lock_events)
                nodes.append(plant)
                executor.add_node(plant)
            else:
                assert loop is not None

                def spin(done: Callable[[], bool]) -> None:
                    while not done():
                        executor.spin_once(timeout_sec=0.01)

                loop.start_plant(collector, spin, startup_timeout_s)
                if rt_cpu is not None:
                    others = set(os.sched_getaffinity(0)) - {rt_cpu}
                    if others:
                        # After the forks: the children keep the full mask. Restored when the
                        # run ends: a caller that lives on (a test session, a notebook) kept
                        # one CPU, and its later children inherited it (numba then saw one
                        # CPU, and a later realtime run put plant, controller and recorder
                        # on that one CPU: plant/reset went unanswered).
                        mask = set(os.sched_getaffinity(0))
                        pin_threads(others)
            # /clock is hot too: it comes once per step, and polled only by the executor's
            # housekeeping (every 10 ms) the recorder fell behind at the compiled core's lockstep
            # rate (measured: 397 sequence gaps in 20,001 clock messages).
            if taps is not None and processes and recorder is not None:
                taps.attach_recorder(recorder)  # realtime: what the recorder receives
            elif taps is not None:
                taps.attach(plant, controller_node)  # the live view beside: no DDS reader
            spinner = DirectSpinner(executor, hot_subscriptions(
                nodes, ('joint_states', 'drive/command', 'controller/analysis', 'clock')),
                nap_s=REALTIME_NAP_S if realtime else 0.0,
                pollers=[feed.poll] if feed is not None else [],
                housekeepers=[taps.rearm] if taps is not None else [])

            def progress_now() -> int:
                return plant.sim.step_index if plant is not None else len(stamps)

            def finished() -> bool:
                if plant is not None:
                    return plant.finished.done()
                assert loop is not None
                return loop.procs['plant'].poll() is not None

            if realtime:
                assert loop is not None
                reset_when_streaming(collector, spinner, loop, recorder, epoch, startup_timeout_s)
            t_start = time.monotonic()
            progress = {'t': t_start, 'step': -1}
            cpu0.update(cpu_now(loop))
            cpu_last.update(cpu0)

            def check() -> None:
                now = time.monotonic()
                if loop is not None:
                    for name, proc in loop.procs.items():
                        if proc.poll() not in (None, 0, EXIT_FAULT):
                            raise RunError(f'{name} exited with code {proc.returncode}: '
                                           f'{loop.log_tail(name)}')
                    # An exited process reads None: its last reading stands (an update with
                    # None lost the plant's CPU figure when it ended before dz-run looked).
                    cpu_last.update({n: v for n, v in cpu_now(loop).items() if v is not None})
                    # Memory: growth from 20% of the run to its end (a leak shows as a slope).
                    rss_late.update(rss_now(loop))
                    if not rss_early and now - t_start > 0.2 * duration + 2.0:
                        rss_early.update(rss_late)
                step = progress_now()
                if step != progress['step']:
                    progress.update(t=now, step=step)
                elif step <= 0 and now - t_start > startup_timeout_s:
                    raise RunError(f'the loop did not start within {startup_timeout_s} s: '
                                   'the controller never answered the first state '
                                   '(discovery failed?)')
                elif step > 0 and now - progress['t'] > stall_timeout_s:
                    raise RunError(f'the loop stalled at sample {step}: no progress for '
                                   f'{stall_timeout_s} s')

            spinner.spin_until(finished, check)
        except KeyboardInterrupt as err:  # SIGINT / SIGTERM, in the loop or its start-up
            stopped = stop_error(err)
        with signals_deferred():  # a second signal must not cut the teardown short
            wall = time.monotonic() - t_start
            if fold is not None:
                fold()
            if taps is not None:
                taps.flush()  # the live view ends on the run's last samples
            fault, steps, counters = wind_down(
                plant, controller_node, loop, spinner, recorder, stopped, stamps, diagnostics,
                controller_diag, duration, plant_cfg.rate_hz)
            if feed is not None:
                feed.poll()   # what the processes wrote after the spinner's last round
            if recorder is not None:
                recording = recorder.close()
    finally:
        if mask is not None:
            pin_threads(mask)
        if loop is not None:
            loop.close()
        for node in nodes:
            node.destroy_node()
        release_context(context)
        if feed is not None:
            feed.close()
        shutil.rmtree(workdir, ignore_errors=True)

    # Keep samples 0..N-1 (the controller also answers the final state, which is not applied;
    # after a signal N is where the plant stopped).
    n_ns = round(duration * 1e9) if stopped is None else round(steps * 1e9 / plant_cfg.rate_hz)
    keep = [i for i, s in enumerate(stamps) if s < n_ns]
    _columns(rows, names, samples)
    trimmed = {k: [v[i] for i in keep] for k, v in samples.items()}
    summary: dict[str, Any] = {}
    failure: DzServoError | None = None
    if realtime:
        rt_wall = run_wall_s(diagnostics, wall)
        summary['realtime'] = realtime_summary(
            diagnostics, controller_diag,
            {n: (100.0 * (cpu_last[n] - cpu0[n]) / rt_wall if rt_wall and n in cpu_last
                 and cpu_last[n] is not None and cpu0.get(n) is not None else None)
             for n in cpu0},
            float(sections['run'].get('min_on_time_ratio', MIN_ON_TIME_RATIO)))
        wall = rt_wall
        summary['realtime']['rss_growth_mb'] = {
            n: round(rss_late[n] - rss_early[n], 2) if n in rss_early and n in rss_late
            else None for n in ('plant', 'controller')}
        if fault is None and not summary['realtime']['held']:
            failure = RealtimeNotHeld('; '.join(summary['realtime']['failures']))
    if stopped is not None:
        failure = stopped
        summary['interrupted'] = str(stopped)
    if fault is not None:
        failure = DriveFault(fault)
    summary.update(tracking_figures(
        [stamps[i] for i in keep], trimmed, plant_cfg.rate_hz, steps,
        locked_intervals(lock_events, steps),
        None if stopped is None else ('SIGTERM' if stopped.exit_code == 143 else 'SIGINT')))
    summary.update({
        'late': counters['late'] + counters['missed'] if realtime else counters['stale'],
        'rejected': counters['rejected'], 'steps': steps,
        'foreign_commands': int_or(diagnostics.get('foreign_commands'), 0),
        'duration_s': duration, 'wall_s': wall, 'steps_per_s': steps / wall if wall else None,
        'clock_mode': plant_cfg.clock_mode,
        'controller': sections.get('controller', {}).get('controller', 'afrc'),
        'inverse': sections.get('controller', {}).get('inverse', 'smooth'),
    })
    if fault is not None:
        summary['fault'] = fault
    if recording is not None:
        summary['bag'] = recording['bag']
        summary['recorded'] = {t: v['received'] for t, v in recording['topics'].items()}
        summary['recording_loss'] = recording['sequence_gaps'] + recording['stamp_gaps']
    return RunResult(scenario=scenario, summary=summary, steps=steps, wall_s=wall,
                     out_dir=out_dir, samples=trimmed, failure=failure)
