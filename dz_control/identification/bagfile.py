"""Reading a recorded sweep (``joint_states`` + ``drive/command``) from a bag.

:func:`read_sweep_bag` turns a rosbag2 MCAP bag into a
:class:`~dz_control.identification.record.SweepRecord` with the project's one bag reader
(:class:`dz_control.bag.BagReader`: CRC-checked, a corrupt chunk skipped and reported); no rclpy.
"""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from dz_control.errors import BagReadError, IdentificationError
from dz_control.identification.record import SweepRecord

__all__ = ['read_sweep_bag']

_JOINT_STATE = 'sensor_msgs/msg/JointState'


def _stamp_s(msg: Any) -> float:
    """Header stamp of a deserialized message (s)."""
    return float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)


def read_sweep_bag(path: str | os.PathLike[str], joint: str = '',
                   state_topic: str = 'joint_states',
                   command_topic: str = 'drive/command') -> tuple[SweepRecord, str]:
    """Read a recorded sweep from a rosbag2 MCAP bag with the one bag reader
    (:class:`~dz_control.bag.BagReader`, the reader of dz-analyze and its replay).

    Topics match by name suffix, so ``/joint_states`` and ``/ns/joint_states`` both count; the
    header stamps (sim time) are used, not the recording times. A corrupt chunk is skipped (the
    fit uses the rest) and a message that does not decode, or carries a non-finite value, is
    left out; what was lost is printed on stderr as a warning.

    Args:
        path: Bag directory (rosbag2, MCAP storage) or ``.mcap`` file.
        joint: Actuated joint name; ``''`` takes the command's single joint name.
        state_topic: Topic of the plant's ``sensor_msgs/JointState`` states.
        command_topic: Topic of the ``sensor_msgs/JointState`` voltage commands.

    Returns:
        The record and the joint name used.

    Raises:
        BagReadError: The bag cannot be opened (exit code 2).
        IdentificationError: The bag lacks the topics or the joint.
    """
    from dz_control.bag import BagReader  # the bag package costs ~0.1 s; offline path only

    def matches(topic: str, name: str) -> bool:
        return topic == name or topic.endswith('/' + name.strip('/'))

    try:
        reader = BagReader(path)
    except BagReadError as err:
        raise BagReadError(f'could not open bag {path}: {err}') from None
    commands: list[Any] = []
    states: list[Any] = []
    skipped = 0
    for m in reader.messages():
        is_cmd, is_state = matches(m.topic, command_topic), matches(m.topic, state_topic)
        if not (is_cmd or is_state) or m.msgtype != _JOINT_STATE:
            continue
        try:
            msg = m.decode()
            row = (_stamp_s(msg), [str(n) for n in msg.name], [float(e) for e in msg.effort])
        except Exception:  # noqa: BLE001 - rosbags' CDR decoder raises many types on garbage
            skipped += 1
            continue
        (commands if is_cmd else states).append(row)
    topics = reader.report.topics
    for rows, topic in ((states, state_topic), (commands, command_topic)):
        if not rows:
            raise IdentificationError(
                f'bag {path} has no {topic!r} topic of type {_JOINT_STATE} (has: '
                f'{", ".join(sorted(topics)) or "none"}); record both joint_states and '
                'drive/command during the sweep')
    if not joint:
        single = {names[0] for _, names, _ in commands if len(names) == 1}
        joint = single.pop() if len(single) == 1 else ''
    if not joint:
        raise IdentificationError(
            f'bag {path}: no single-joint command found; set the joint parameter')

    def series(rows: list[Any]) -> tuple[list[float], list[float]]:
        t: list[float] = []
        v: list[float] = []
        for stamp, names, effort in rows:
            if joint in names and len(effort) == len(names):
                value = effort[names.index(joint)]
                if math.isfinite(value) and math.isfinite(stamp):
                    t.append(stamp)
                    v.append(value)
        return t, v

    ct, cv = series(commands)
    st, tq = series(states)
    for problem in reader.report.problems + (
            [f'{skipped} message(s) could not be decoded: skipped'] if skipped else []):
        print(f'identify: WARNING {path}: {problem}', file=sys.stderr)
    if not ct or not st:
        raise IdentificationError(
            f'bag {path}: {len(ct)} commands and {len(st)} states for joint {joint!r}; check the '
            'joint name and that the bag holds a sweep')
    return SweepRecord(command_t=np.asarray(ct), command_v=np.asarray(cv),
                       state_t=np.asarray(st), torque=np.asarray(tq)), joint
