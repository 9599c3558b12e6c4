"""Reading a recorded sweep (``joint_states`` + ``drive/command``) from a bag.

:func:`read_sweep_bag` turns a rosbag2 (or ROS 1) bag into a
:class:`~dz_control.identification.record.SweepRecord`, with rosbags (no rclpy).
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from dz_control.errors import IdentificationError
from dz_control.identification.record import SweepRecord

__all__ = ['read_sweep_bag']


def _stamp_s(msg: Any) -> float:
    """Header stamp of a deserialized message (s)."""
    return float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)


def read_sweep_bag(path: str | os.PathLike[str], joint: str = '',
                   state_topic: str = 'joint_states',
                   command_topic: str = 'drive/command') -> tuple[SweepRecord, str]:
    """Read a recorded sweep from a rosbag2 (or ROS 1) bag with rosbags' ``AnyReader``.

    Topics match by name suffix, so ``/joint_states`` and ``/ns/joint_states`` both count; the
    header stamps (sim time) are used, not the recording times.

    Args:
        path: Bag directory (rosbag2) or file.
        joint: Actuated joint name; ``''`` takes the command's single joint name.
        state_topic: Topic of the plant's ``sensor_msgs/JointState`` states.
        command_topic: Topic of the ``sensor_msgs/JointState`` voltage commands.

    Returns:
        The record and the joint name used.

    Raises:
        IdentificationError: if the bag cannot be read or lacks the topics or the joint.
    """
    # Lazy: rosbags costs ~0.1 s to import and only the offline path reads bags; the live node
    # (dz_control.ros.identify_node) imports this package at start-up.
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    def matches(topic: str, name: str) -> bool:
        return topic == name or topic.endswith('/' + name.strip('/'))

    try:
        reader = AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except Exception as err:  # noqa: BLE001 - rosbags raises several unrelated types
        raise IdentificationError(f'could not open bag {path}: {err}') from None
    try:
        states = [c for c in reader.connections if matches(c.topic, state_topic)]
        commands = [c for c in reader.connections if matches(c.topic, command_topic)]
        for conns, topic in ((states, state_topic), (commands, command_topic)):
            if not conns:
                raise IdentificationError(
                    f'bag {path} has no {topic!r} topic (has: '
                    f'{", ".join(sorted({c.topic for c in reader.connections})) or "none"}); '
                    'record both joint_states and drive/command during the sweep')
        ct: list[float] = []
        cv: list[float] = []
        for conn, _, raw in reader.messages(connections=commands):
            msg = reader.deserialize(raw, conn.msgtype)
            names = list(msg.name)
            if not joint and len(names) == 1:
                joint = names[0]
            if joint in names and len(msg.effort) == len(names):
                ct.append(_stamp_s(msg))
                cv.append(float(msg.effort[names.index(joint)]))
        if not joint:
            raise IdentificationError(
                f'bag {path}: no single-joint command found; set the joint parameter')
        st: list[float] = []
        tq: list[float] = []
        for conn, _, raw in reader.messages(connections=states):
            msg = reader.deserialize(raw, conn.msgtype)
            names = list(msg.name)
            if joint in names and len(msg.effort) == len(names):
                st.append(_stamp_s(msg))
                tq.append(float(msg.effort[names.index(joint)]))
    finally:
        reader.close()
    if not ct or not st:
        raise IdentificationError(
            f'bag {path}: {len(ct)} commands and {len(st)} states for joint {joint!r}; check the '
            'joint name and that the bag holds a sweep')
    return SweepRecord(command_t=np.asarray(ct), command_v=np.asarray(cv),
                       state_t=np.asarray(st), torque=np.asarray(tq)), joint
