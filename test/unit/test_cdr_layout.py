"""The raw-CDR JointState layout (dz_plant/ros/cdr.py) against rclpy's own deserializer: what
the nodes publish without message objects is the message a subscriber gets, and the bulk
reader of kept bytes agrees with reading them one by one."""
from __future__ import annotations

import struct

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from dz_plant.ros.cdr import JointStateLayout

NAMES = ['reference', 'error', 'u', 'V', 'theta_hat_1']


def _message(stamp_ns: int, position: list[float]) -> JointState:
    msg = JointState(name=NAMES, position=position)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    return msg


def test_encode_deserializes_as_the_message_and_reads_back():
    layout = JointStateLayout(NAMES, len(NAMES))
    values = [0.1, -2.5e-5, 3.0, 1e300, -0.0]
    data = layout.encode(1_234_567_890_123, position=values)
    assert layout.matches(data) and layout.stamp_ns(data) == 1_234_567_890_123
    assert layout.values(data)[0] == tuple(values)
    back = deserialize_message(data, JointState)
    want = _message(1_234_567_890_123, values)
    assert back == want
    # rclpy's own bytes (with its padding, 8 bytes longer here) are another stream's: read
    # through decode, they give the same message.
    theirs = serialize_message(want)
    assert JointStateLayout.decode(theirs) == want


def test_positions_many_agrees_with_one_by_one_and_refuses_another_stream():
    layout = JointStateLayout(NAMES, len(NAMES))
    rng = np.random.default_rng(5)
    rows = rng.normal(size=(300, len(NAMES))) * 10.0 ** rng.integers(-300, 300, (300, 1))
    stamps = np.arange(300, dtype=np.int64) * 500_000 + 3 * 1_000_000_000 - 7
    datas = [layout.encode(int(s), position=r.tolist()) for s, r in zip(stamps, rows)]
    got_stamps, got = layout.positions_many(datas)
    assert got_stamps.tolist() == [layout.stamp_ns(d) for d in datas] == stamps.tolist()
    assert got.tolist() == [list(layout.values(d)[0]) for d in datas]   # bitwise
    other = JointStateLayout(['reference', 'error', 'u', 'W', 'theta_hat_1'], len(NAMES))
    assert layout.positions_many(datas + [other.encode(0, position=[0.0] * 5)]) is None
    assert layout.positions_many(datas[:3] + [datas[3][:-8]]) is None
    assert layout.positions_many([]) is None


def test_read_gives_stamp_and_every_array_of_a_three_array_stream():
    names = ['cart', 'pole']
    layout = JointStateLayout(names, 2, 2, 2)
    stamp = 7 * 1_000_000_000 + 500_000
    data = layout.encode(stamp, (0.5, -1.25), (2.0, 1e-300), (-3.0, 4.5))
    assert layout.read(data) == (stamp, (0.5, -1.25), (2.0, 1e-300), (-3.0, 4.5))
    msg = deserialize_message(data, JointState)
    assert list(msg.name) == names and list(msg.effort) == [-3.0, 4.5]
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (7, 500_000)
    # A wrong array length is refused, not written as another message.
    with pytest.raises(struct.error):
        layout.encode(stamp, (0.5,), (2.0, 1.0), (0.0, 0.0))
