"""QoS and stamp conventions shared by every node on the loop's topics."""
from __future__ import annotations

from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['COMMAND_QOS', 'FAULT_QOS', 'REALTIME_QOS', 'STATE_QOS', 'ns_to_stamp', 'stamp_to_ns']

#: QoS of joint_states and drive/command: reliable, so lockstep never loses a step, and deep
#: enough for a recorder that falls behind for a while: with a history of 100 (50 ms at 2 kHz)
#: a recorder in another process lost 0.3-1.2% of the samples on this loaded 2-core host
#: (acknowledgements came later than 50 ms) and 2000 lost none at 3,000 lockstep steps/s; with
#: the compiled core lockstep runs at 8,000 steps/s, where 2000 samples are 0.25 s and a fresh
#: clone's test run under load lost 64 of 20,000: 10,000 keeps 1.2 s at that rate.
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                       reliability=ReliabilityPolicy.RELIABLE)

#: QoS of the realtime hot readers (the controller's joint_states, the plant's drive/command):
#: best effort, newest only. The publishers stay STATE_QOS (reliable, deep), so a recorder still
#: gets every message; a best-effort reader matches a reliable writer. Only the newest state is
#: worth computing on and only the newest answer is worth applying; reliable depth 10 instead
#: cost about 0.005 of on-time ratio in the prototype, and a reliable 2,000-deep queue worked
#: through oldest first was why the old design applied answers to states a second old.
REALTIME_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.BEST_EFFORT)

#: QoS of the plant's realtime ``drive/command`` reader: best effort, a few deep, drained on
#: every tick (newest fresh wins): deep enough that every command, a duplicate or a late one,
#: is seen and counted (depth 1 overwrote 60% of duplicated answers unseen).
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=16,
                         reliability=ReliabilityPolicy.BEST_EFFORT)

#: QoS of ``drive/fault`` (std_msgs/String): one latched message that must arrive.
FAULT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stamp_to_ns(stamp: Any) -> int:
    """``builtin_interfaces/Time`` to integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int, stamp: Any) -> Any:
    """Fill a ``builtin_interfaces/Time`` from integer nanoseconds and return it."""
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)
    return stamp
