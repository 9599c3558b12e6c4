"""The controller's end of the loop link as a process of its own, for test_loop_link.py:
answers each newest state with a fixed voltage for its stamp until the plant closes the link
or a signal stops it, then prints how many states it answered.

Why a process: as a thread of the test's interpreter it shared the GIL with the test's
executor (2,000 states a second in, 2,000 rogue commands out), and its answers came late.
On CI the plant's on-time ratio was 0.047 that way; here 0.24-1.0.

Usage: ``python link_answerer.py READ_FD WRITE_FD VOLTS`` (the fds inherited).
"""
from __future__ import annotations

import signal
import sys

from dz_plant.loop_link import LoopLink
from dz_plant.ros.cdr import JointStateLayout


def main(argv: list[str]) -> int:
    read_fd, write_fd, volts = int(argv[0]), int(argv[1]), float(argv[2])
    link = LoopLink(read_fd, write_fd)
    layout = JointStateLayout(['motor'], 0, 0, 1)
    running = [True]

    def stop(*_: object) -> None:
        running[0] = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    answered = 0
    while running[0] and not link.closed_by_peer:
        if not link.wait(50_000_000):
            continue
        states = link.receive()
        if states:
            stamp = JointStateLayout.stamp_ns(states[-1])
            link.send(layout.encode(stamp, effort=(volts,)))
            answered += 1
    link.close()
    print(answered, flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
