"""The live view in a process of its own, fed through shared memory (issue 16, "It must not
cost the loop").

Beside a lockstep run the view's Python ran in the run's process: with the in-process taps
(:mod:`~dz_control.ros.live.tap`) no DDS reader was left, and still the ratio of steps/s with
the view to without moved between 0.57 and 1.06 (:data:`~dz_control.ros.live.tap.MEASURED`);
a bare Python thread waking at 100 Hz beside the loop cost as much, so the interpreter lock
shared with the loop's only thread was the suspect. Here the view runs in its own process
(its own interpreter, on the other core) and the loop's thread only copies a message into a
shared block when the view asks for one:

* :class:`SharedView` (the view's side) reads the block with the same interface as
  ``LiveTaps`` (``mode``, ``slots[topic].take()``), each sample once, and raises the stream's
  *want* flag at every take (pull).
* :class:`SharedTaps` (the run's side). With the in-process nodes of a lockstep run the nodes
  carry no tap at all between requests: at each housekeeping turn of the loop (every 10 ms,
  the display period) :meth:`SharedTaps.rearm` hangs a one-shot tap on each node whose stream
  is wanted; it copies the next message into the block (for the state, its encoding) and
  takes itself off. Fed by dz-run's recorder (realtime, a process apart from the loop), each
  message costs the recorder a byte read and the wanted one a copy. :meth:`SharedTaps.flush`
  mirrors the newest of each at the end (the nodes keep their last: ``published_state``,
  ``last_command``, ``last_analysis``), so the last sample of a run is what the viewer ends
  on. A sample shown is the first after the view's previous tick, at most one display period
  old.

Why, measured with ``dz-bench``'s interleaved windows (the taps taken off and put back every
0.1 s within one lockstep run, :mod:`~dz_control.tools.bench.live_windows`; 2026-12-25), as
steps/s with the taps over steps/s without:

* push, the first design (each stream copied at most every 2 ms, decided by a clock read per
  message): 0.947 and 0.953 with no view process; 0.956 and 0.944 with the view and a client;
* pull with a tap on every message (a byte read each): 0.967 and 0.971 without the view
  process; in-process slots alone, no copy at all: 0.975-0.987; with the view, dz-bench
  0.958 (three runs 0.955-0.960; its A/A control 1.003);
* armed one-shot taps (this design), with the view and a client: 0.9985 (three runs
  0.995-1.009; A/A 1.004). A Python call per message, not the copies, was the cost.

The block: a header (byte 0: the run's ``mode``, undecided, in-process taps, or DDS; bytes
1-3: the streams' want flags) and one slot per stream, each a sequence counter (a seqlock: odd
while written), a length and the CDR bytes. A reader that meets an odd or changed counter
takes nothing that tick and gets the sample at the next one.
"""
from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from multiprocessing import resource_tracker, shared_memory
from typing import Any

from dz_control.ros.live.tap import LiveTaps

__all__ = ['SLOT_BYTES', 'SharedTaps', 'SharedView']

#: Room for one message (bytes): a JointState of a dozen names and values is about 400.
SLOT_BYTES = 4096
_TOPICS = ('joint_states', 'drive/command', 'controller/analysis')
_MODES = (None, 'tap', 'dds')
_HEADER = 8
_WANT = 1                        # header byte of stream i's want flag: _WANT + i
_SLOT = 16 + SLOT_BYTES          # seq (u64), length (u32), pad (u32), bytes
_U64 = struct.Struct('<Q')
_U32 = struct.Struct('<I')


def _offset(i: int) -> int:
    return _HEADER + i * _SLOT


class SharedTaps(LiveTaps):
    """:class:`~dz_control.ros.live.tap.LiveTaps` that also mirror the streams into a shared
    block for a view in another process (:class:`SharedView`, by :attr:`name`), one message
    per request of the view (see the module docstring).

    Attributes:
        name: The shared block's name (``SharedView(name)``).
    """

    def __init__(self) -> None:
        super().__init__()
        self._shm = shared_memory.SharedMemory(create=True, size=_HEADER + len(_TOPICS) * _SLOT)
        self.name = self._shm.name
        self._buf: memoryview | None = self._shm.buf
        self._buf[:_HEADER] = bytes(_HEADER)
        self._seq = [0] * len(_TOPICS)
        self._too_big = 0
        self._armed: list[tuple[Any, str, Callable[..., None]]] = []
        self._controller: Any = None
        self._encode: Callable[[Any], bytes] | None = None

    def attach(self, plant: Any = None, controller: Any = None) -> None:
        """As :meth:`LiveTaps.attach`, but armed on request: the in-process nodes carry no tap
        until the view wants a sample; :meth:`rearm` (the loop's housekeeping turn) then
        hangs a one-shot tap on the node, which copies the next message into the block and
        takes itself off. Between requests the loop runs exactly as without the view."""
        super().attach(plant, controller)
        if self.mode == 'tap':
            self._controller = controller
            self._encode = self.slots['joint_states'].encode
            self._armed = [(plant, 'state_tap', self._state_once),
                           (controller, 'command_tap', self._command_once),
                           (controller, 'analysis_tap', self._analysis_once)]
            for obj, name, _ in self._armed:
                setattr(obj, name, None)
        self._set_mode()

    def rearm(self) -> None:
        """Hang a one-shot tap on each in-process node whose stream the view wants (called by
        the loop's thread every 10 ms, the display period); nothing while paused
        (:meth:`pause`)."""
        buf = self._buf
        if buf is None or self._parked is not None:
            return
        for i, (obj, name, once) in enumerate(self._armed):
            if buf[_WANT + i] and getattr(obj, name) is None:
                setattr(obj, name, once)

    def _state_once(self, stamp_ns: int, position: Sequence[float], velocity: Sequence[float],
                    effort: Sequence[float]) -> None:
        self.plant.state_tap = None
        self._mirror(0, self._encode((stamp_ns, position, velocity, effort)))

    def _command_once(self, data: bytes) -> None:
        self._controller.command_tap = None
        self._mirror(1, data)

    def _analysis_once(self, data: bytes) -> None:
        self._controller.analysis_tap = None
        self._mirror(2, data)

    def attach_recorder(self, recorder: Any) -> None:
        """As :meth:`LiveTaps.attach_recorder`, and the taps also mirror into the block."""
        super().attach_recorder(recorder)
        self._set_mode()

    def _set_mode(self) -> None:
        if self._buf is not None:
            self._buf[0] = _MODES.index(self.mode)

    def _recorder_puts(self) -> dict[str, Callable[[bytes], None]]:
        puts = super()._recorder_puts()
        return {topic: self._mirroring(_TOPICS.index(topic), puts[topic]) for topic in puts}

    def _mirroring(self, i: int, put: Callable[[bytes], None]) -> Callable[[bytes], None]:
        """``put``, then the bytes into slot ``i`` of the block when the view wants one."""
        want = _WANT + i

        def put_and_mirror(data: bytes) -> None:
            put(data)
            buf = self._buf
            if buf is not None and buf[want]:
                self._mirror(i, data)
        return put_and_mirror

    def _mirror(self, i: int, data: bytes) -> None:
        """Copy ``data`` into slot ``i`` (seqlock) and lower the stream's want flag."""
        buf = self._buf
        if buf is None:
            return
        buf[_WANT + i] = 0
        n = len(data)
        if n > SLOT_BYTES:
            self._too_big += 1
            return
        off = _offset(i)
        seq = self._seq[i] + 1
        _U64.pack_into(buf, off, seq)             # odd: being written
        _U32.pack_into(buf, off + 8, n)
        buf[off + 16:off + 16 + n] = data
        _U64.pack_into(buf, off, seq + 1)         # even: complete
        self._seq[i] = seq + 1

    def flush(self) -> None:
        """Mirror the newest sample of each stream (the end of a run), wanted or not: the
        in-process nodes' last (:meth:`~dz_plant.ros.plant_node.PlantNode.published_state`,
        the controller's ``last_command`` / ``last_analysis``), or the recorder's."""
        if self._armed:
            state = self.plant.published_state()
            newest = [None if state is None else self._encode(state),
                      self._controller.last_command, self._controller.last_analysis]
        else:
            newest = [self.slots[t].value for t in _TOPICS]
        for i, data in enumerate(newest):
            if data is not None:
                self._mirror(i, data)

    def close(self) -> None:
        """Release and remove the block (the view has stopped); the taps then mirror nothing."""
        self._buf = None  # the memoryview must go first
        self._shm.close()
        try:
            self._shm.unlink()
        except FileNotFoundError:
            pass


class _SharedSlot:
    """One stream of the block, read as :class:`~dz_control.ros.live.tap.Slot` is."""

    __slots__ = ('_buf', '_off', '_want', '_taken')

    def __init__(self, buf: memoryview, i: int) -> None:
        self._buf = buf
        self._off = _offset(i)
        self._want = _WANT + i
        self._taken = 0

    def take(self) -> bytes | None:
        """The newest sample's CDR bytes if it was not taken yet, else ``None``; asks the run
        for the next message of the stream either way."""
        buf, off = self._buf, self._off
        buf[self._want] = 1
        seq = _U64.unpack_from(buf, off)[0]
        if seq == self._taken or seq & 1:
            return None
        n = _U32.unpack_from(buf, off + 8)[0]
        data = bytes(buf[off + 16:off + 16 + min(n, SLOT_BYTES)])
        if _U64.unpack_from(buf, off)[0] != seq:
            return None  # written meanwhile: the next tick takes the newer one
        self._taken = seq
        return data


class SharedView:
    """The view's side of a :class:`SharedTaps` block: ``mode`` and ``slots`` as
    :class:`~dz_control.ros.live.tap.LiveTaps` has them."""

    def __init__(self, name: str) -> None:
        self._shm = shared_memory.SharedMemory(name=name)
        # The run's process owns the block: this process's resource tracker must not remove
        # it (or warn of a leak) when this process ends.
        resource_tracker.unregister(self._shm._name, 'shared_memory')  # type: ignore[attr-defined]
        self._buf = self._shm.buf
        self.slots = {t: _SharedSlot(self._buf, i) for i, t in enumerate(_TOPICS)}

    @property
    def mode(self) -> str | None:
        """``None`` until the run attached, then ``'tap'`` or ``'dds'``."""
        return _MODES[self._buf[0]] if self._buf[0] < len(_MODES) else None

    def close(self) -> None:
        """Detach from the block."""
        self.slots = {}
        self._buf = None  # type: ignore[assignment]
        self._shm.close()
