"""Raw CDR of the loop's ``sensor_msgs/JointState`` messages, without message objects.

A message object costs more than its content on the 2 kHz paths: rclpy serializes a JointState
with a dozen names in about 12 us and deserializes it in about 30 us (measured here: 7.6 and
16 us with three names), against 1.4 us to write and 0.6 us to read the bytes directly. The
names and the array lengths of a stream do not change, so :class:`JointStateLayout` lays the
message out once (XCDR1, little endian, the encoding rmw_fastrtps publishes) and from then on
writes (:meth:`~JointStateLayout.encode`) or reads (:meth:`~JointStateLayout.values`) only the
stamp and the arrays. ``Publisher.publish(bytes)`` publishes raw CDR; a subscription created
with ``raw=True`` hands over the bytes.

A received message is read through the layout only when its length, names and array counts
are those of the stream (:meth:`~JointStateLayout.matches`; alignment padding is not
compared, since writers leave it uninitialized); any other message is deserialized normally.
The layout is written here rather than taken from ``rclpy.serialization.serialize_message``,
whose buffer has uninitialized padding and 8 trailing bytes beyond the message (rosbags then
refuses the recorded message: "CDR message size mismatch").
"""
from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

__all__ = ['JointStateLayout']

_HEADER = b'\x00\x01\x00\x00'  # CDR_LE encapsulation


class JointStateLayout:
    """The byte layout of a JointState stream with fixed names and array lengths.

    Args:
        names: ``JointState.name``.
        n_position, n_velocity, n_effort: The arrays' lengths.
    """

    def __init__(self, names: Sequence[str], n_position: int, n_velocity: int = 0,
                 n_effort: int = 0) -> None:
        buf = bytearray(_HEADER)
        checked: list[tuple[int, int]] = []   # (start, end) of bytes that identify the stream

        def align(n: int) -> None:
            # Alignment is relative to the start of the CDR body (after the encapsulation).
            while (len(buf) - 4) % n:
                buf.append(0)

        def put(data: bytes) -> None:
            checked.append((len(buf), len(buf) + len(data)))
            buf.extend(data)

        buf.extend(b'\x00' * 8)                       # stamp: sec (int32), nanosec (uint32)
        put(struct.pack('<I', 1) + b'\x00')           # frame_id '' (length 1: the NUL)
        align(4)
        put(struct.pack('<I', len(names)))
        for name in names:
            raw = name.encode() + b'\x00'
            align(4)
            put(struct.pack('<I', len(raw)) + raw)
        self._arrays: list[tuple[int, struct.Struct]] = []
        for n in (n_position, n_velocity, n_effort):
            align(4)
            put(struct.pack('<I', n))
            if n:
                align(8)
            fmt = struct.Struct(f'<{n}d')
            self._arrays.append((len(buf), fmt))
            buf.extend(b'\x00' * fmt.size)
        #: The message with zero stamp and values (zero padding).
        self.template = bytes(buf)
        # Adjacent identifying regions merged, each kept with its template bytes: one slice
        # comparison per region (the per-region generator cost ~4 us a message, measured).
        merged: list[list[int]] = []
        for a, b in checked:
            if merged and merged[-1][1] == a:
                merged[-1][1] = b
            else:
                merged.append([a, b])
        self._checked = [(a, b, self.template[a:b]) for a, b in merged]
        self._size = len(buf)
        # The whole message in one struct call each way: the stamp and the arrays as fields,
        # the bytes between them as constant strings (writing) or pad bytes (reading). Three
        # pack_into calls on a copied bytearray took 10.5-12.7 us a message on the realtime
        # loop's hot paths; in a warm timeit loop (least of 5, 2026-12-17) writing took 3.7-5.0
        # us that way and 1.6-1.9 us in one pack call, reading 1.6-1.8 against 1.0-1.3 us.
        fields = [(4, 'iI', 8)] + [(off, f'{f.size // 8}d', f.size) for off, f in self._arrays]
        write, read, consts, at = '<', '<', [], 0
        for off, code, size in fields:
            write += f'{off - at}s{code}'
            read += f'{off - at}x{code}'
            consts.append(self.template[at:off])
            at = off + size
        write += f'{len(buf) - at}s'
        consts.append(self.template[at:])
        self._write = struct.Struct(write).pack
        self._read = struct.Struct(read).unpack_from
        self._consts = tuple(consts)
        self._counts = (n_position, n_velocity, n_effort)

    def matches(self, data: bytes | memoryview) -> bool:
        """Whether ``data`` is a message of this stream (same length, names and counts)."""
        if len(data) != self._size:
            return False
        for a, b, expected in self._checked:
            if data[a:b] != expected:
                return False
        return True

    def encode(self, stamp_ns: int, position: Sequence[float] = (),
               velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> bytes:
        """The CDR bytes of a message of this stream with these stamp (ns) and values.

        Raises:
            struct.error: when an array's length is not the stream's.
        """
        c0, c1, c2, c3, c4 = self._consts
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        return self._write(c0, sec, nsec, c1, *position, c2, *velocity, c3, *effort, c4)

    @staticmethod
    def stamp_ns(data: bytes | memoryview) -> int:
        """The header stamp (ns) of a JointState in CDR."""
        sec, nsec = struct.unpack_from('<iI', data, 4)
        return sec * 1_000_000_000 + nsec

    def values(self, data: bytes | memoryview) -> tuple[tuple[float, ...], ...]:
        """``(position, velocity, effort)`` of a message of this stream."""
        return self.read(data)[1:]

    def read(self, data: bytes | memoryview) -> tuple[int, tuple[float, ...],
                                                      tuple[float, ...], tuple[float, ...]]:
        """``(stamp ns, position, velocity, effort)`` of a message of this stream, in one
        struct call."""
        flat = self._read(data)
        n_p, n_v, _ = self._counts
        a, b = 2 + n_p, 2 + n_p + n_v
        return flat[0] * 1_000_000_000 + flat[1], flat[2:a], flat[a:b], flat[b:]

    def positions_many(self, datas: Sequence[bytes]) -> tuple[np.ndarray, np.ndarray] | None:
        """``(stamps ns (n,) int64, positions (n, n_position) float64)`` of many messages at
        once, or ``None`` unless every one is of this stream (then read them one by one).

        For a collector that keeps the raw bytes during a run and reads them after it: one
        NumPy pass instead of a match and an unpack per message in the loop (about 4 us a
        message on the lockstep hot path, measured 2026-12-16)."""
        if not datas or any(len(d) != self._size for d in datas):
            return None
        arr = np.frombuffer(b''.join(datas), dtype=np.uint8).reshape(len(datas), self._size)
        for a, b, expected in self._checked:
            if not (arr[:, a:b] == np.frombuffer(expected, dtype=np.uint8)).all():
                return None
        sec = arr[:, 4:8].copy().view('<i4')[:, 0].astype(np.int64)
        nsec = arr[:, 8:12].copy().view('<u4')[:, 0].astype(np.int64)
        offset, fmt = self._arrays[0]
        n = fmt.size // 8
        pos = arr[:, offset:offset + 8 * n].copy().view('<f8').reshape(len(datas), n)
        return sec * 1_000_000_000 + nsec, pos

    @staticmethod
    def decode(data: bytes | memoryview) -> JointState:
        """A message object from raw bytes (for messages of another layout)."""
        return deserialize_message(bytes(data), JointState)
