"""The live view beside a run in the same process (``dz-run --live``), and the mechanism a
view draws (the scenario's plant, or a bag's): shared by ``dz-live``, ``dz-run`` and
``dz-bench``, which as tools may not import one another."""
from __future__ import annotations

import atexit
import json
import subprocess
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any

from dz_control.errors import RunError
from dz_control.ros.live.shared import SharedTaps
from dz_control.ros.processes import stop_processes
from dz_control.ros.live.tap import LiveTaps
from dz_control.scenario import apply_overrides, load_scenario

__all__ = ['DEFAULT_PORT', 'LiveTaps', 'SharedTaps', 'plant_for_view', 'start_beside']

#: The Foxglove WebSocket port ``dz-live`` and ``dz-run --live`` serve on by default.
DEFAULT_PORT = 8765


def plant_for_view(scenario: str | None, sets: Sequence[str],
                   embedded: dict[str, Any] | None = None) -> tuple[str | None, dict[str, Any]]:
    """The model and ``physics.*`` (prefix removed) of the plant to draw: the scenario's plant
    section (or ``embedded``, a bag's plant parameters), with ``--set plant.*`` applied.

    Raises:
        ParameterError: unknown scenario, malformed ``--set``.
    """
    sections: dict[str, dict[str, Any]] = (load_scenario(scenario) if scenario
                                           else {'plant': dict(embedded or {})})
    apply_overrides(sections, sets=sets)
    plant = sections.get('plant', {})
    model = plant.get('model')
    physics = {k.split('.', 1)[1]: v for k, v in plant.items() if k.startswith('physics.')}
    return (model if isinstance(model, str) and model else None), physics


def start_beside(port: int, scenario: str | None, sets: Sequence[str] = (),
                 timeout_s: float = 20.0, announce: bool = True,
                 taps: LiveTaps | None = None) -> tuple[Callable[[], None], str]:
    """Start the live view beside a run in this process (``dz-run --live``); return a function
    that stops it and its ``ws://host:port`` address, once it serves.

    Given :class:`~dz_control.ros.live.shared.SharedTaps` (``dz-run --live``), a process of
    its own reading the taps' shared block (:mod:`~dz_control.ros.live.shared`: the loop's
    interpreter is not shared with the view). Otherwise a thread with its own ROS context.
    Given ``taps`` (passed to the run too:
    ``run_scenario(..., taps=taps)``), the loop's newest state, command and analysis come from
    the in-process nodes' slots (:mod:`~dz_control.ros.live.tap`: no DDS reader, so no extra
    delivery on the loop's thread), or, when the run's nodes are processes (realtime), from
    DDS subscriptions; without ``taps``, from DDS subscriptions. Its Python work is a tick at
    the display rate; the WebSocket work is the sender thread's and the SDK's. It stops when this process exits (the stop function is registered with
    :mod:`atexit`; calling it again does nothing).

    Args:
        port: WebSocket port (0: any free port).
        scenario: Scenario name or file, for the mechanism (``None``: from the joint names).
        sets: ``--set`` items; the ``plant.*`` ones apply.
        timeout_s: How long it may take to serve (s).
        announce: Print ``live view: ws://...`` once it serves.
        taps: The slots the run beside feeds (:class:`~dz_control.ros.live.tap.LiveTaps`).

    Raises:
        ParameterError: unknown scenario or malformed ``--set``.
        RunError: it did not serve (port taken...) within ``timeout_s``.
    """
    model, physics = plant_for_view(scenario, [s for s in sets if s.startswith('plant.')])
    if isinstance(taps, SharedTaps):
        return _start_process(port, model, physics, timeout_s, announce, taps)
    from dz_control.ros.live.node import serve

    stop, ready = threading.Event(), threading.Event()
    box: dict[str, Any] = {}

    def run() -> None:
        try:
            serve(port=port, model=model, physics=physics, stop=stop, taps=taps,
                  ready=lambda url: (box.update(url=url), ready.set()))
        except Exception as err:  # noqa: BLE001 - reported; the run goes on without the view
            box['error'] = err
            if ready.is_set():
                print(f'dz-run: live view stopped: {err}', file=sys.stderr, flush=True)
        finally:
            ready.set()

    thread = threading.Thread(target=run, name='dz-live', daemon=True)
    thread.start()
    if not ready.wait(timeout_s) or 'url' not in box:
        stop.set()
        raise RunError(f'--live: {box.get("error") or f"no server within {timeout_s:g} s"}')
    if announce:
        print(f'live view: {box["url"]} (Foxglove: Open connection, Foxglove WebSocket)',
              flush=True)

    def halt() -> None:
        stop.set()
        thread.join(timeout=5.0)

    atexit.register(halt)
    return halt, box['url']


def _start_process(port: int, model: str | None, physics: dict[str, Any], timeout_s: float,
                   announce: bool, taps: SharedTaps) -> tuple[Callable[[], None], str]:
    """:func:`start_beside` for :class:`~dz_control.ros.live.shared.SharedTaps`: the view in
    its own process (:mod:`~dz_control.ros.live.view_process`), reading the taps' block."""
    proc = subprocess.Popen(
        [sys.executable, '-m', 'dz_control.ros.live.view_process', '--shared', taps.name,
         '--port', str(port), *(['--model', model] if model else []),
         '--physics', json.dumps(physics)],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.append(proc.stdout.readline().strip()),
                              daemon=True)
    reader.start()
    reader.join(timeout_s)
    first = lines[0] if lines else ''
    done = [False]

    def halt() -> None:
        if done[0]:
            return
        done[0] = True
        stop_processes([proc], timeout_s=5.0)   # SIGINT: the view cleans up and exits 0
        taps.close()

    if not first.startswith('serving '):
        halt()
        why = first.removeprefix('error: ') if first else f'no server within {timeout_s:g} s'
        raise RunError(f'--live: {why}')
    url = first.removeprefix('serving ')
    if announce:
        print(f'live view: {url} (Foxglove: Open connection, Foxglove WebSocket)', flush=True)
    atexit.register(halt)
    return halt, url
