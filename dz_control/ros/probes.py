"""Measurement probes for dz-bench: a realtime run with its final diagnostics and per-process
CPU, the lockstep plant against a trivial responder, and a recorder under a publishing load."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from dz_control.bag import BagReader
from dz_control.errors import RunError
from dz_control.procfs import cpu_seconds, rss_mb
from dz_control.ros.compose import parse_diagnostics, stop_processes, write_params_file
from dz_control.ros.spinner import DirectSpinner, hot_subscriptions
from dz_plant.ros.plant_node import PlantNode
from dz_plant.ros.qos import STATE_QOS, ns_to_stamp

__all__ = ['lockstep_trivial_once', 'publish_at', 'realtime_once', 'recording_once']


def realtime_once(sections: dict[str, dict[str, Any]], workdir: Path) -> dict[str, float]:
    """One realtime run: controller and plant processes; figures from the plant's final
    diagnostics, CPU and memory from /proc."""


    duration_s = float(sections['run']['duration_s'])
    params = workdir / 'bench_params.yaml'
    write_params_file(params, sections)
    env = dict(os.environ)
    procs = {name: subprocess.Popen([sys.executable, '-m', module, '--ros-args',
                                     '--params-file', str(params)],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
             for name, module in (('controller', 'dz_control.ros.controller_node'),
                                  ('plant', 'dz_plant.ros.plant_node'))}
    context = Context()
    rclpy.init(context=context, args=[])
    node = Node('bench_probe', context=context)
    final: dict[str, str] = {}

    def on_diag(msg: DiagnosticArray) -> None:
        values = parse_diagnostics(msg)
        if values.get('final') == 'True':
            final.update(values)

    node.create_subscription(DiagnosticArray, 'diagnostics', on_diag, 100)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    cpu0 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
    t0 = time.monotonic()
    rss_early: dict[str, float] = {}
    rss_late: dict[str, float] = {}
    deadline = t0 + duration_s + 60.0
    try:
        while procs['plant'].poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.2)
            elapsed = time.monotonic() - t0
            if not rss_early and elapsed > 0.2 * duration_s + 5.0:
                rss_early = {n: rss_mb(p.pid) for n, p in procs.items()}
            if procs['plant'].poll() is None:
                rss_late = {n: rss_mb(p.pid) for n, p in procs.items()}
                cpu1 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
                wall = elapsed
        end = time.monotonic() + 3.0
        while not final and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
    finally:
        stop_processes(procs.values(), timeout_s=10.0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    if not final:
        raise RunError('the plant published no final diagnostics (did it start?)')
    ticks = int(final['ticks'])
    missed = int(final['missed_commands'])
    out = {
        'rate_hz': float(final['rate_hz']),
        'jitter_p50_us': float(final['jitter_p50_us']),
        'jitter_p99_us': float(final['jitter_p99_us']),
        'jitter_max_us': float(final['jitter_max_us']),
        'latency_p50_us': float(final['latency_p50_us']),
        'latency_p99_us': float(final['latency_p99_us']),
        'on_time_ratio': 1.0 - missed / ticks if ticks else float('nan'),
        'late_ticks': float(final['late_ticks']),
    }
    for n in procs:
        out[f'cpu_percent_{n}'] = 100.0 * (cpu1[n] - cpu0[n]) / wall
        if rss_early:
            out[f'rss_growth_mb_{n}'] = rss_late[n] - rss_early[n]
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
