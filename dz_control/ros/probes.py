"""Measurement probes for dz-bench: a recorded realtime run through dz-run's composition (with
or without a CPU hog), the lockstep plant against a trivial responder, a recorder under a
publishing load, and what sim time costs a lockstep step."""
from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from dz_control.bag import BagReader
from dz_control.errors import RunError
from dz_plant.errors import DriveFault
from dz_control.ros.compose import run_scenario, stop_processes
from dz_control.ros.spinner import DirectSpinner, hot_subscriptions, time_source_subscriptions
from dz_plant.ros.plant_node import PlantNode
from dz_plant.ros.qos import STATE_QOS, ns_to_stamp
from dz_plant.ros.take import take

__all__ = ['REALTIME_FIGURES', 'clock_cost_us', 'cpu_hog', 'lockstep_pair_once',
           'lockstep_trivial_once', 'publish_at', 'realtime_once', 'recording_once']


#: Numeric figures of a realtime run, from the summary's ``realtime`` object.
REALTIME_FIGURES = ('on_time_ratio', 'latency_p50_us', 'latency_p99_us', 'jitter_p50_us',
                    'jitter_p99_us', 'jitter_max_us',
                    'rate_hz', 'missed', 'stale', 'skipped_states', 'torque_off_events',
                    'late_ticks', 'overruns')


def cpu_hog() -> subprocess.Popen[Any]:
    """A one-core CPU hog (a Python busy loop, normal priority, any CPU)."""
    return subprocess.Popen([sys.executable, '-c', 'while True: pass'])


def realtime_once(sections: dict[str, dict[str, Any]], workdir: Path,
                  hog: bool = False) -> dict[str, Any]:
    """One recorded realtime run through dz-run's composition (:func:`run_scenario`), as a
    user runs it: the figures of its ``realtime`` object, its tracking RMSE, its outcome
    (``held``, ``not_held``, ``fault``, or ``no_start``: the loop could not start, e.g.
    ``plant/reset`` unanswered, with why in ``fault``) and whether its counters agree with its
    bag. A run that could not start no longer ends the whole bench (it did, session 14).

    Args:
        hog: Run a one-core CPU hog beside it.
    """
    bag = workdir / f'rt-{time.monotonic_ns()}'
    hog_proc = cpu_hog() if hog else None
    try:
        result = run_scenario('pmsm', sections, out_dir=bag, record=True)
    except DriveFault as err:  # faulted while streaming, before sample 0
        return {'outcome': 'fault', 'fault': str(err)}
    except RunError as err:    # never started: the other runs still give their figures
        return {'outcome': 'no_start', 'fault': str(err)}
    finally:
        if hog_proc is not None:
            hog_proc.kill()
            hog_proc.wait()
    s = result.summary
    rt = s['realtime']
    out: dict[str, Any] = {k: rt[k] for k in REALTIME_FIGURES}
    out['cpu_percent'] = rt['cpu_percent']
    out['rss_growth_mb'] = rt.get('rss_growth_mb', {})
    out['tracking_rmse'] = s['tracking_rmse']
    out['outcome'] = ('fault' if s.get('fault') else 'held' if rt['held'] else 'not_held')
    if s.get('fault'):
        out['fault'] = s['fault']
    rec = s.get('recorded', {})
    steps = s['steps']
    # The bag holds states 0..N but the periods stepped unpublished after a stall over 20 ms
    # (overruns), and the answers to every state the controller computed on (the states it
    # never saw, overruns among them, are its skipped states).
    overruns = rt.get('overruns') or 0
    out['bag_consistent'] = bool(
        rec.get('/joint_states') == steps + 1 - overruns and rt['skipped_states'] is not None
        and abs(rec.get('/drive/command', 0) + rt['skipped_states'] - (steps + 1)) <= 1)
    # With what the check subtracts, so that a run found inconsistent can be checked by hand.
    out['bag_counts'] = {'joint_states': rec.get('/joint_states'),
                         'drive_command': rec.get('/drive/command'), 'steps': steps,
                         'overruns': overruns, 'skipped_states': rt['skipped_states']}
    return out


def lockstep_trivial_once(duration_s: float) -> float:
    """Steps/s of the lockstep plant alone: a responder answering every state with 0.2 V."""


    context = Context()
    rclpy.init(context=context, args=[])
    plant = PlantNode(parameter_overrides={'clock_mode': 'lockstep', 'duration_s': duration_s},
                      context=context)
    responder = Node('bench_responder', context=context)
    try:
        pub = responder.create_publisher(JointState, 'drive/command', STATE_QOS)
        cmd = JointState(name=[plant.actuated_name], effort=[0.2])

        def answer(msg: JointState) -> None:
            cmd.header.stamp = msg.header.stamp
            pub.publish(cmd)

        responder.create_subscription(JointState, 'joint_states', answer, STATE_QOS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(plant)
        executor.add_node(responder)
        spinner = DirectSpinner(executor, hot_subscriptions([plant, responder],
                                                            ('joint_states', 'drive/command')))
        spinner.spin_until(lambda: plant.sim.step_index > 0)
        t0, k0 = time.perf_counter(), plant.sim.step_index
        spinner.spin_until(plant.finished.done)
        return (plant.sim.step_index - k0) / (time.perf_counter() - t0)
    finally:
        plant.destroy_node()
        responder.destroy_node()
        rclpy.try_shutdown(context=context)


def lockstep_pair_once(duration_s: float, use_sim_time: bool) -> float:
    """Steps/s of the pmsm scenario's plant and controller in lockstep on one executor (as
    dz-run composes them, without recorder and collector), the controller's ``use_sim_time``
    as given: the A/B of what sim time costs the loop. Run each in a fresh process (a run's
    rate varied by 2x from one to the next on a shared host; compare the best of many)."""
    from dz_control.ros.controller_node import ControllerNode
    from dz_control.scenario import load_scenario

    sections = load_scenario('pmsm')
    context = Context()
    rclpy.init(context=context, args=[])
    nodes: list[Node] = []
    try:
        nodes.append(ControllerNode(context=context, parameter_overrides={
            **sections['controller'], 'clock_mode': 'lockstep', 'use_sim_time': use_sim_time}))
        nodes.append(PlantNode(context=context, parameter_overrides={
            **sections['plant'], 'clock_mode': 'lockstep', 'duration_s': duration_s}))
        plant = nodes[1]
        executor = SingleThreadedExecutor(context=context)
        for node in nodes:
            executor.add_node(node)
        spinner = DirectSpinner(executor, hot_subscriptions(nodes, ('joint_states',
                                                                    'drive/command')))
        spinner.spin_until(lambda: plant.sim.step_index > 0)
        t0, k0 = time.perf_counter(), plant.sim.step_index
        spinner.spin_until(plant.finished.done)
        return (plant.sim.step_index - k0) / (time.perf_counter() - t0)
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def clock_cost_us(sim_nodes: int, take_every: int, steps: int = 1200,
                  repeats: int = 60) -> float:
    """What publishing ``/clock`` costs a lockstep step (us), as the plant does (one a step,
    ``STATE_QOS``), with ``sim_nodes`` nodes on ``use_sim_time`` whose ``TimeSource`` clock is
    taken and set every ``take_every`` steps: 1 is an executor serving it every step, 120 the
    direct-take spinner's once per 10 ms housekeeping turn at 12,000 steps/s.

    The least over ``repeats`` blocks of ``steps``: the figure a shared host's preemption
    leaves alone (whole lockstep runs on it varied by 2x from run to run).
    """
    context = Context()
    rclpy.init(context=context, args=[])
    source = Node('bench_clock_source', context=context)
    nodes = [Node(f'bench_sim_time_{i}', context=context,
                  parameter_overrides=[Parameter('use_sim_time', value=True)])
             for i in range(sim_nodes)]
    try:
        pub = source.create_publisher(Clock, '/clock', STATE_QOS)
        subs = time_source_subscriptions(nodes)
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() < sim_nodes:
            if time.monotonic() > deadline:
                raise RunError('the sim-time nodes never matched /clock')
            time.sleep(0.01)
        msg = Clock()
        best = float('inf')
        for _ in range(repeats):
            t0 = time.perf_counter()
            for k in range(steps):
                ns_to_stamp(k * 500_000, msg.clock)
                pub.publish(msg)
                if k % take_every == 0:
                    for sub in subs:
                        taken = take(sub)
                        if taken is not None:
                            sub.callback(taken[0])
            best = min(best, (time.perf_counter() - t0) / steps)
        return best * 1e6
    finally:
        for node in [*nodes, source]:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def publish_at(rate_hz: float, seconds: float, publish: Callable[[int], None]) -> None:
    start = time.perf_counter()
    for k in range(int(rate_hz * seconds)):
        target = start + k / rate_hz
        while (now := time.perf_counter()) < target:
            if target - now > 3e-4:
                time.sleep(target - now - 2e-4)
        publish(k)


def recording_once(rate_hz: float, seconds: float, workdir: Path) -> tuple[int, int]:
    """Offer three JointState topics at ``rate_hz`` each to a recorder process; (sent, got)."""


    bag = workdir / f'rec-{rate_hz:.0f}-{time.monotonic_ns()}'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'dz_control.ros.record_node', '--ros-args',
         '-p', f'output_dir:={bag.parent}', '-p', f'bag_name:={bag.name}',
         '-p', f'rate_hz:={rate_hz}',
         '-p', 'topics:=[joint_states, drive/command, controller/analysis]'],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    context = Context()
    rclpy.init(context=context, args=[])
    node = Node('bench_publisher', context=context)
    topics = ('joint_states', 'drive/command', 'controller/analysis')
    pubs = [node.create_publisher(JointState, t, STATE_QOS) for t in topics]
    try:
        deadline = time.monotonic() + 30.0
        while any(p.get_subscription_count() == 0 for p in pubs):
            if time.monotonic() > deadline:
                raise RunError('the recorder never subscribed')
            time.sleep(0.05)
        msgs = [JointState(name=['motor'], position=[0.1], velocity=[0.2], effort=[0.3]),
                JointState(name=['motor'], effort=[0.05]),
                JointState(name=[f's{i}' for i in range(12)], position=[0.1] * 12)]
        period_ns = round(1e9 / rate_hz)

        def publish(k: int) -> None:
            for pub, msg in zip(pubs, msgs):
                ns_to_stamp(k * period_ns, msg.header.stamp)
                pub.publish(msg)

        publish_at(rate_hz, seconds, publish)
        for pub in pubs:
            pub.wait_for_all_acked(Duration(seconds=5))
        time.sleep(0.5)
    finally:
        stop_processes([proc], timeout_s=30.0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    got = sum(1 for _ in BagReader(bag).messages())
    return 3 * int(rate_hz * seconds), got
