"""Probe of the two-host loop (run in the plant's namespace by scripts/twohost.sh).

Subscribes ``joint_states`` (local), ``controller/analysis`` and the controller's
``diagnostics`` (over the link) and the plant's diagnostics; waits for the plant's final
diagnostics (it stops at ``duration_s``) and writes the figures as JSON:

* ``rate_hz``: states per second seen here; ``tracking_rmse``: of the controller's error;
* ``latency_p50_us``/``p99``: the plant's state-publish to command-receive time (round trip
  over the link, the controller and any added delay);
* ``link_p50_us``/``p99``: analysis arrival minus state arrival here (same stamp), i.e. the
  state's trip to the other namespace, the control law and the way back, without the delay
  the injector adds to commands only;
* the plant's counters (missed commands, late ticks, stale).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from dz_plant.ros.qos import STATE_QOS
from dz_plant.ros.qos import stamp_to_ns


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--duration', type=float, required=True, help='plant duration_s (s)')
    p.add_argument('--delay-ms', type=float, default=0.0, help='added delay (for the record)')
    p.add_argument('--out', required=True, help='JSON file to write')
    p.add_argument('--startup-timeout', type=float, default=60.0, help='s')
    args = p.parse_args()
    rclpy.init()
    node = Node('twohost_probe')
    state_arrival: dict[int, int] = {}
    link_ns: list[int] = []
    errors: list[float] = []
    final: dict[str, str] = {}
    controller_seen = {'diag': False}

    def on_state(msg: JointState) -> None:
        state_arrival[stamp_to_ns(msg.header.stamp)] = time.monotonic_ns()

    def on_analysis(msg: JointState) -> None:
        t = state_arrival.pop(stamp_to_ns(msg.header.stamp), None)
        if t is not None:
            link_ns.append(time.monotonic_ns() - t)
        errors.append(msg.position[2])

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            if st.name.endswith('servo drive') and values.get('final') == 'true':
                final.update(values)
            if st.name.endswith(': controller'):
                controller_seen['diag'] = True

    node.create_subscription(JointState, 'joint_states', on_state, STATE_QOS)
    node.create_subscription(JointState, 'controller/analysis', on_analysis, STATE_QOS)
    node.create_subscription(DiagnosticArray, 'diagnostics', on_diag, 100)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    start = time.monotonic()
    first = None
    try:
        while not final:
            ex.spin_once(timeout_sec=0.05)
            if first is None and errors:
                first = time.monotonic()
            limit = args.startup_timeout if first is None else args.duration * 4 + 30
            if time.monotonic() - (start if first is None else first) > limit:
                print(f'twohost_probe: no {"analysis" if first is None else "final state"} '
                      f'within {limit} s (discovery over the link failed?)', file=sys.stderr)
                return 1
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    link = np.asarray(link_ns, dtype=float) / 1e3
    e = np.asarray(errors[:round(args.duration * 2000)])
    figures = {
        'delay_ms': args.delay_ms, 'duration_s': args.duration,
        'rate_hz': float(final.get('rate_hz', 'nan')),
        'tracking_rmse': float(np.sqrt(np.mean(e ** 2))) if e.size else math.nan,
        'max_error': float(np.max(np.abs(e))) if e.size else math.nan,
        'analysis_received': int(e.size),
        'latency_p50_us': float(final.get('latency_p50_us', 'nan')),
        'latency_p99_us': float(final.get('latency_p99_us', 'nan')),
        'link_p50_us': float(np.percentile(link, 50)) if link.size else math.nan,
        'link_p99_us': float(np.percentile(link, 99)) if link.size else math.nan,
        'controller_diagnostics_seen': controller_seen['diag'],
        **{k: int(final[k]) for k in ('step', 'missed_commands', 'late_ticks', 'overruns',
                                      'stale_commands', 'rejected_commands') if k in final},
    }
    with open(args.out, 'w') as f:
        json.dump(figures, f, indent=2)
        f.write('\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
