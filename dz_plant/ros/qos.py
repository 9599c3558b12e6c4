"""QoS and stamp conventions shared by every node on the loop's topics."""
from __future__ import annotations

from typing import Any

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['STATE_QOS', 'ns_to_stamp', 'stamp_to_ns']

#: QoS of joint_states and drive/command: reliable, so lockstep never loses a step, and 1 s deep:
#: with a history of 100 (50 ms at 2 kHz) a recorder in another process lost 0.3-1.2% of the
#: samples on this loaded 2-core host (acknowledgements came later than 50 ms); 2000 lost none.
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                       reliability=ReliabilityPolicy.RELIABLE)


def stamp_to_ns(stamp: Any) -> int:
    """``builtin_interfaces/Time`` to integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int, stamp: Any) -> Any:
    """Fill a ``builtin_interfaces/Time`` from integer nanoseconds and return it."""
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)
    return stamp
