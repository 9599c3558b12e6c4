"""The live view of ``dz-run --live`` in a process of its own (:mod:`~dz_control.ros.live.shared`):
started by :func:`~dz_control.ros.live.beside.start_beside`, never by a user.

``python -m dz_control.ros.live.view_process --shared NAME --port PORT [--model M] [--physics
JSON]`` serves the block ``NAME`` (a :class:`~dz_control.ros.live.shared.SharedTaps`) to
Foxglove, prints ``serving ws://HOST:PORT`` once it serves (or ``error: ...``), and stops on
SIGTERM / SIGINT or when the process that started it is gone.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import threading
from collections.abc import Sequence

from dz_control.ros.live.node import serve
from dz_control.ros.live.shared import SharedView
from dz_plant.signals import install_stop_handlers

__all__ = ['main']


#: The view process's niceness (0-19; higher is lower priority).
NICE = 10


def _watch_parent(stop: threading.Event, parent: int) -> None:
    while not stop.wait(0.5):
        if os.getppid() != parent:
            stop.set()   # the run's process is gone: nothing more to show


def _leave_the_loop_cpu() -> None:
    """Run off the last CPU, the realtime loop's by default (``cpu`` = -1, dz_plant/rt.py).
    Started before the run places itself, the view inherited every CPU and ran on the loop's
    in the gaps of its FIFO threads. Measured on session 8's host (a loop that fills its CPU,
    pairs of 3 s runs): the on-time ratio fell by 0.032 with the view unpinned and by 0.021
    pinned, inside the pairs' spread; kept as the safe placement."""
    try:
        cpus = os.sched_getaffinity(0)
        if len(cpus) > 1:
            os.sched_setaffinity(0, cpus - {max(cpus)})
    except (AttributeError, OSError):
        pass  # no affinity here: the view runs where the scheduler puts it


def main(argv: Sequence[str] | None = None) -> int:
    """Serve the block until stopped; exit 0, or 1 when the server could not start."""
    p = argparse.ArgumentParser(prog='python -m dz_control.ros.live.view_process')
    p.add_argument('--shared', required=True)
    p.add_argument('--port', type=int, default=0)
    p.add_argument('--model', default=None)
    p.add_argument('--physics', default='{}')
    args = p.parse_args(argv)
    # A display runs below the loop: on 2 cores the view and its client share the core that
    # the loop process's DDS threads need. Measured in lockstep (dz-bench --only live
    # --repeats 6, twice each, interleaved): 1.001 and 0.950 with it, 0.938 and 0.973
    # without, inside the pairs' own spread (0.88-1.10); kept as the safe order.
    try:
        os.nice(NICE)
    except OSError:
        pass  # not permitted to lower it (never refused for a nice > 0 on Linux)
    _leave_the_loop_cpu()
    install_stop_handlers()
    stop = threading.Event()
    threading.Thread(target=_watch_parent, args=(stop, os.getppid()), daemon=True).start()
    view = SharedView(args.shared)
    try:
        serve(port=args.port, model=args.model, physics=json.loads(args.physics), stop=stop,
              taps=view, ready=lambda url: print(f'serving {url}', flush=True))
    except KeyboardInterrupt:
        return 0
    except Exception as err:  # noqa: BLE001 - said to the run, which stops the view
        print(f'error: {err}', flush=True)
        return 1
    finally:
        view.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
