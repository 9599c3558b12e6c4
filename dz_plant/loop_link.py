"""A private, direct link between the realtime plant and its controller: two pipes that carry
the loop's own raw CDR messages (states one way, commands the other) with one wake-up each
way, where DDS took four.

Why: the loop's latency on a shared CPU is the transport's. A state published through Fast DDS
reaches the controller through a receive thread of the controller's process, which then
wakes the controller's loop thread; the command comes back the same way. On the hosts of
docs/RELIABILITY.md that bare round trip alone (no physics, no control law:
:mod:`dz_control.ros.round_trip`) took p50 200-325 us of the 500 us period. Over a pipe the
writer's ``write()`` wakes the reader's loop thread directly (figures in docs/RELIABILITY.md,
"The loop link"). The topics are still published on DDS for everyone else; only the loop's
own hand-off leaves it.

dz-run makes the pipes and hands each process its two ends as inherited file descriptors
(``loop_link: "READ_FD,WRITE_FD"``). So no other process can write to the plant's command
pipe: on the link, the drive obeys its controller only (a rogue's commands on DDS are not
read at all). Left empty, the nodes talk DDS as before (a manual two-terminal setup, two
hosts).

Framing: each message is a 4-byte little-endian length and the bytes, written in one
``write()``; a write of at most ``PIPE_BUF`` (4,096 bytes on Linux) is atomic, so frames of
one writer never interleave. Writes never block: a full pipe (a stalled reader) drops the
message, counted (:attr:`LoopLink.dropped`).
"""
from __future__ import annotations

import errno
import os
import select
import struct
import time

from dz_plant.errors import ParameterError

__all__ = ['MAX_MESSAGE_BYTES', 'LoopLink', 'link_pipes']

_LEN = struct.Struct('<I')
#: Largest message (bytes) with its length: one atomic pipe write.
MAX_MESSAGE_BYTES = 4096 - _LEN.size


class LoopLink:
    """One side of the link: reads messages from ``read_fd`` and writes to ``write_fd``.

    Attributes:
        dropped: Messages not sent: the pipe was full, or the other side had closed it.
        too_big: Messages not sent: over :data:`MAX_MESSAGE_BYTES`.
        closed_by_peer: Whether the other side closed its end (read end-of-file, or a write
            found no reader).
    """

    def __init__(self, read_fd: int, write_fd: int) -> None:
        for fd in (read_fd, write_fd):
            try:
                os.fstat(fd)
            except OSError as err:
                raise ParameterError(f'loop_link: file descriptor {fd} is not open ({err}); '
                                     "dz-run sets it, leave it '' otherwise") from None
        os.set_blocking(read_fd, False)
        os.set_blocking(write_fd, False)
        self._read_fd = read_fd
        self._write_fd = write_fd
        self._rlist = [read_fd]
        self._pending = b''
        self.dropped = 0
        self.too_big = 0
        self.closed_by_peer = False

    @classmethod
    def from_parameter(cls, value: str, parameter: str = 'loop_link') -> LoopLink | None:
        """The link named by a node's parameter ``"READ_FD,WRITE_FD"``; ``None`` for ``''``.

        Raises:
            ParameterError: not two file descriptors, or not open in this process.
        """
        if not value:
            return None
        parts = value.split(',')
        if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
            raise ParameterError(f'{parameter}: expected "READ_FD,WRITE_FD" (two file '
                                 f"descriptors dz-run passes), got {value!r}")
        return cls(int(parts[0]), int(parts[1]))

    def send(self, data: bytes) -> bool:
        """Write one message; never blocks. Returns whether it was written."""
        if len(data) > MAX_MESSAGE_BYTES:
            self.too_big += 1
            return False
        try:
            os.write(self._write_fd, _LEN.pack(len(data)) + data)
            return True
        except BlockingIOError:
            self.dropped += 1
        except OSError as err:
            if err.errno not in (errno.EPIPE, errno.EBADF):
                raise
            self.dropped += 1
            self.closed_by_peer = True
        return False

    def wait(self, timeout_ns: int) -> bool:
        """Block until a message may be read or ``timeout_ns`` passes; whether one may.
        (``select``: its timeout is in microseconds, where ``poll`` and ``epoll`` take whole
        milliseconds, more than the plant's wait to its deadline.)"""
        timeout_s = max(timeout_ns, 0) / 1e9
        if self.closed_by_peer:
            # At end of file the pipe stays readable: select would return at once, and a
            # FIFO-priority loop waiting on it would spin its CPU away. Nothing will come.
            time.sleep(timeout_s)
            return False
        return bool(select.select(self._rlist, (), (), timeout_s)[0])

    def receive(self) -> list[bytes]:
        """Every complete message that has arrived, oldest first (may be empty)."""
        chunks = [self._pending] if self._pending else []
        while True:
            try:
                chunk = os.read(self._read_fd, 65536)
            except BlockingIOError:
                break
            if not chunk:
                self.closed_by_peer = True
                break
            chunks.append(chunk)
            if len(chunk) < 65536:
                break
        buf = b''.join(chunks)
        out: list[bytes] = []
        at, end = 0, len(buf)
        while end - at >= _LEN.size:
            n = _LEN.unpack_from(buf, at)[0]
            if end - at - _LEN.size < n:
                break
            out.append(buf[at + _LEN.size:at + _LEN.size + n])
            at += _LEN.size + n
        self._pending = buf[at:]
        return out

    def close(self) -> None:
        """Close both descriptors. Idempotent."""
        for fd in (self._read_fd, self._write_fd):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._read_fd = self._write_fd = -1


def link_pipes() -> tuple[tuple[int, int], tuple[int, int]]:
    """The two pipes of one link: ``(plant_fds, controller_fds)``, each ``(read, write)``,
    inheritable (for ``subprocess.Popen(pass_fds=...)``); the caller closes all four after
    starting both processes."""
    state_r, state_w = os.pipe()      # plant -> controller
    cmd_r, cmd_w = os.pipe()          # controller -> plant
    for fd in (state_r, state_w, cmd_r, cmd_w):
        os.set_inheritable(fd, True)
    return (cmd_r, state_w), (state_r, cmd_w)
