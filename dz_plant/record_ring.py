"""A single-writer ring of timestamped messages in shared memory: how the realtime loop hands
its samples to the recorder without one more DDS delivery per message.

Why: in a realtime run every state, command and analysis message of the loop went to the
recorder (in dz-run's process, on the other CPU) as one more DDS delivery, made on the loop's
shared CPU by the publishing thread: three of the five deliveries of a tick, about 30 us of CPU
each on the host of docs/RELIABILITY.md, with the loop at 92-94 % of its CPU. A write here is
two ``struct.pack_into`` and one slice copy. The recorder drains the ring from its own process
a few dozen times a second (:mod:`dz_control.ros.record_node`, ``rings``) and writes the same
CDR bytes to the bag. The topics are still published: any other subscriber (``ros2 bag
record``, a live view) gets them through DDS as before, and pays its own delivery.

The block: a 64-byte header (magic, version, capacity, slot size, then the count of messages
ever written) and ``capacity`` slots, each ``(sequence u64, time ns u64, length u32, pad u32,
bytes[slot_bytes rounded up to 8])``. Message ``i`` goes to slot ``i % capacity`` with sequence ``i + 1``
(written last), then the count becomes ``i + 1``. The reader takes messages from where it left
off up to the count, and checks each slot's sequence before and after copying it: a slot the
writer lapped meanwhile is counted lost, never returned torn. A reader further behind than the
capacity loses the oldest messages, counted (:attr:`RecordRing.lost`): the writer never waits.

Memory order: the writer's stores must become visible in program order (the data, then the
sequence, then the count). x86-64 guarantees it (TSO), and CPython adds no reordering of its
own; weakly ordered CPUs (aarch64) do not, so :func:`rings_supported` is false there and
dz-run records through DDS as before.

Atomic words: the count and each slot's sequence are 8-byte aligned and stored and loaded
through a ``memoryview`` of format ``'Q'`` (CPython's ``memcpy`` of 8 bytes: one aligned move,
atomic on x86-64). ``struct``'s ``'<Q'`` packs byte by byte, low byte first, so a reader on
the other CPU could see a count between two values (0x1FF -> 0x2FF or 0x100): version 1 did,
read its position backwards and handed over thousands of messages again (a writer process at
full speed against a reader: 7,955 and 8,145 duplicates in 2 of 3 runs of 300,000; the
ring-fed bags of session 11 with twice the commands). The reader also never moves back, even
if it read a smaller count.
"""
from __future__ import annotations

import platform
import struct
import time
from collections.abc import Callable
from multiprocessing import resource_tracker, shared_memory

from dz_plant.errors import ParameterError

__all__ = ['DEFAULT_CAPACITY', 'DEFAULT_SLOT_BYTES', 'RecordRing', 'RingError', 'attach_ring',
           'ring_writer', 'rings_supported']

#: Slots of a ring: 4.1 s at 2 kHz, the longest the recorder may stall without a loss.
DEFAULT_CAPACITY = 8192
#: Largest message a slot holds (bytes): a JointState of a dozen names is about 400.
DEFAULT_SLOT_BYTES = 1024
_MAGIC = 0x445A5247           # 'DZRG'
_VERSION = 2                  # 2: aligned slots, the count and sequences as atomic words
_HEADER = 64
_HEAD = struct.Struct('<IIII')          # magic, version, capacity, slot bytes
_COUNT_AT = 16
_COUNT_WORD = _COUNT_AT // 8
_TIME_LEN = struct.Struct('<QI4x')      # after the slot's sequence word: time ns, length
_SLOT_HEAD_BYTES = 8 + _TIME_LEN.size   # 24


def _stride(slot_bytes: int) -> int:
    """Bytes per slot: the head and the data rounded up to 8, so every sequence is aligned."""
    return _SLOT_HEAD_BYTES + (slot_bytes + 7) // 8 * 8


class RingError(ValueError):
    """A ring that cannot be created or attached (wrong name, not a ring, too small)."""


def rings_supported() -> bool:
    """Whether this CPU keeps the writer's stores in order (see the module docstring)."""
    return platform.machine().lower() in ('x86_64', 'amd64', 'i386', 'i686', 'x86')


def attach_ring(name: str, parameter: str) -> RecordRing:
    """:meth:`RecordRing.attach` for a node's ``parameter`` naming the ring ``name``.

    Raises:
        ParameterError: no such ring (the message names the parameter).
    """
    try:
        return RecordRing.attach(name)
    except RingError as err:
        raise ParameterError(f'{parameter}: {err} (dz-run makes the rings of a realtime run; '
                             "leave it '' when running the node yourself)") from None


def ring_writer(ring: RecordRing) -> Callable[[bytes], None]:
    """A callable that writes its bytes to ``ring`` stamped with the wall clock now
    (``CLOCK_REALTIME`` ns, the clock of rmw's receive times): a node's publish tap."""
    write, now = ring.write, time.time_ns

    def write_now(data: bytes) -> None:
        write(data, now())
    return write_now


class RecordRing:
    """One ring (see the module docstring): :meth:`create` by the process that owns it,
    :meth:`attach` by the writer and the reader (or the owner is one of them).

    Attributes:
        name: The shared block's name (what :meth:`attach` takes).
        capacity: Slots.
        slot_bytes: Largest message (bytes).
        lost: Messages the reader will never get: lapped by the writer before it read them.
        too_big: Messages the writer dropped because they exceed :attr:`slot_bytes`.
    """

    def __init__(self, shm: shared_memory.SharedMemory, owner: bool) -> None:
        self._shm = shm
        self._owner = owner
        self.name = shm.name
        buf = shm.buf
        if len(buf) < _HEADER:
            raise RingError(f'shared block {shm.name!r} is not a record ring (too small)')
        magic, version, capacity, slot_bytes = _HEAD.unpack_from(buf, 0)
        if magic != _MAGIC or version != _VERSION:
            raise RingError(f'shared block {shm.name!r} is not a record ring (version '
                            f'{_VERSION})')
        self.capacity = capacity
        self.slot_bytes = slot_bytes
        self._stride = _stride(slot_bytes)
        size = _HEADER + capacity * self._stride
        if len(buf) < size:
            raise RingError(f'shared block {shm.name!r} is shorter than its ring')
        self._buf = buf
        self._bytes = buf[:size]
        self._words = self._bytes.cast('Q')   # the atomic words (see the module docstring)
        self._written = self._words[_COUNT_WORD]              # the writer's count
        self._read = self._written                           # a reader starts at "now"
        self.lost = 0
        self.too_big = 0

    @classmethod
    def create(cls, capacity: int = DEFAULT_CAPACITY,
               slot_bytes: int = DEFAULT_SLOT_BYTES) -> RecordRing:
        """A new, empty ring, owned by this process (:meth:`close` removes it)."""
        if capacity < 1 or slot_bytes < 1:
            raise RingError(f'a ring needs capacity >= 1 and slot_bytes >= 1, got {capacity}, '
                            f'{slot_bytes}')
        size = _HEADER + capacity * _stride(slot_bytes)
        shm = shared_memory.SharedMemory(create=True, size=size)
        shm.buf[:_HEADER] = bytes(_HEADER)
        _HEAD.pack_into(shm.buf, 0, _MAGIC, _VERSION, capacity, slot_bytes)
        ring = cls(shm, owner=True)
        ring._read = 0
        return ring

    @classmethod
    def attach(cls, name: str) -> RecordRing:
        """The ring ``name`` made by another process, to write or read.

        Raises:
            RingError: no such block, or not a ring.
        """
        try:
            shm = shared_memory.SharedMemory(name=name)
        except (FileNotFoundError, ValueError, OSError) as err:
            raise RingError(f'no record ring {name!r}: {err}') from None
        # The owner removes the block: this process's resource tracker must not (nor warn of
        # a leak) when this process ends.
        resource_tracker.unregister(shm._name, 'shared_memory')  # type: ignore[attr-defined]
        try:
            return cls(shm, owner=False)
        except RingError:
            shm.close()
            raise

    # -- the writer ---------------------------------------------------------------------------
    def write(self, data: bytes, time_ns: int) -> None:
        """Append one message stamped ``time_ns``; never blocks (a reader too far behind loses
        the oldest). One writer per ring."""
        n = len(data)
        if n > self.slot_bytes:
            self.too_big += 1
            return
        i = self._written
        buf, words = self._buf, self._words
        off = _HEADER + (i % self.capacity) * self._stride
        word = off >> 3
        words[word] = 0                                   # being written: no sequence
        start = off + _SLOT_HEAD_BYTES
        buf[start:start + n] = data
        _TIME_LEN.pack_into(buf, off + 8, time_ns, n)
        words[word] = i + 1                               # complete
        self._written = i + 1
        words[_COUNT_WORD] = i + 1

    # -- the reader ---------------------------------------------------------------------------
    @property
    def written(self) -> int:
        """Messages ever written to the ring (the writer's count)."""
        return self._words[_COUNT_WORD]

    def read(self, most: int = 0) -> list[tuple[int, int, bytes]]:
        """The messages written since the last read, oldest first, at most ``most`` (0: all),
        as ``(sequence, time_ns, bytes)``; sequences count from 1 and are gapless but for
        :attr:`lost` messages. One reader per ring."""
        buf, words = self._buf, self._words
        cap = self.capacity
        head = max(words[_COUNT_WORD], self._read)   # a count never goes back: neither do we
        if head - self._read > cap:
            self.lost += head - self._read - cap
            self._read = head - cap
        end = head if most <= 0 else min(head, self._read + most)
        out: list[tuple[int, int, bytes]] = []
        stride = self._stride
        for i in range(self._read, end):
            off = _HEADER + (i % cap) * stride
            seq = words[off >> 3]
            t, n = _TIME_LEN.unpack_from(buf, off + 8)
            if seq != i + 1 or n > self.slot_bytes:
                self.lost += 1          # lapped (or being rewritten) before we got to it
                continue
            start = off + _SLOT_HEAD_BYTES
            data = bytes(buf[start:start + n])
            if words[off >> 3] != seq:
                self.lost += 1          # lapped while we copied it
                continue
            out.append((seq, t, data))
        self._read = end
        return out

    def close(self) -> None:
        """Detach; the owner also removes the block. Idempotent."""
        if self._buf is None:
            return
        # The memoryviews must go before the block (an exported buffer keeps it open).
        self._words.release()
        self._bytes.release()
        self._buf = None  # type: ignore[assignment]
        self._shm.close()
        if self._owner:
            try:
                self._shm.unlink()
            except FileNotFoundError:
                pass
