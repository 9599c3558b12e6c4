"""Bag replay: republish a recorded run's topics (raw CDR) with their recorded timing."""
from __future__ import annotations

import importlib
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from dz_control.bag import BagReader

__all__ = ['replay']


def replay(path: str | Path, *, fast: bool = False, rate: float = 1.0,
           topics: Sequence[str] | None = None, args: list[str] | None = None,
           wait_s: float = 2.0) -> int:
    """Republish a bag's topics with their recorded timing (or as fast as possible).

    Messages go out in
    log-time order, raw (the recorded CDR bytes), reliable with a 1000-deep queue. Publishing
    starts once every topic has a subscriber or after ``wait_s`` (s), so that a listener
    started first does not miss the beginning.

    Returns:
        Messages published.
    """
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=ReliabilityPolicy.RELIABLE)
    reader = BagReader(path)
    rclpy.init(args=args)
    node = rclpy.create_node('replay')
    pubs: dict[str, object] = {}
    sent = 0
    def publisher(topic: str, msgtype: str) -> object:
        if topic not in pubs:
            pkg, _, name = msgtype.partition('/msg/')
            cls = getattr(importlib.import_module(f'{pkg}.msg'), name)
            pubs[topic] = node.create_publisher(cls, topic, qos)
        return pubs[topic]

    try:
        for topic, msgtype in reader.report.topics.items():
            if topics is None or topic in topics:
                publisher(topic, msgtype)
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline and not all(
                p.get_subscription_count() for p in pubs.values()):  # type: ignore[attr-defined]
            time.sleep(0.02)
        start_wall = time.monotonic()
        start_log: int | None = None
        for msg in reader.messages(topics):
            pub = publisher(msg.topic, msg.msgtype)
            if not fast:
                start_log = msg.log_time if start_log is None else start_log
                due = start_wall + (msg.log_time - start_log) * 1e-9 / rate
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            pub.publish(msg.data)  # type: ignore[attr-defined]
            sent += 1
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    for problem in reader.report.problems:
        print(f'replay: {problem}', file=sys.stderr)
    return sent
