"""The in-process tap: the live view beside a lockstep run reads the loop's newest samples
from the nodes themselves, not through DDS (issue 16, "It must not cost the loop").

A DDS subscription of the live view is one more reader of every state, command and analysis
message: the middleware delivers each of them once more on the publishing thread, about
36,000 deliveries a second in lockstep, the loop's only thread. With a :class:`LiveTaps`
handed to :func:`~dz_control.ros.compose.run_scenario`, the plant and the controller instead
store each message as they publish it into a :class:`Slot` (one reference store, atomic
under the GIL: no lock, no copy), and the live view reads the slots at its display rate,
encoding the one state it shows. See :data:`MEASURED` for the figures behind the choice.

The tap applies when plant and controller run in the process of the run (lockstep,
``dz-run --live``); ``dz-run --live`` shows them from a process of its own, which reads a
shared block the taps mirror into (:mod:`~dz_control.ros.live.shared`). When they are processes of their own (realtime), the run says so
(:meth:`LiveTaps.attach` without nodes) and the view subscribes through DDS as ``dz-live``
does. ``diagnostics`` (1 Hz a node) always comes through DDS.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from dz_plant.ros.cdr import JointStateLayout

__all__ = ['MEASURED', 'LiveTaps', 'Slot']

#: What the choice rests on (2-core shared host, 2026-12-16). The tap takes the extra
#: deliveries away for certain (no reader, nothing delivered) at the price of one reference
#: store per message; it did not bring the ratio to the 0.95 target. Lockstep runs in one
#: process slow down run after run until the cycle collector frees the finished runs' DDS
#: participants (:mod:`dz_control.tools.bench.live`): the figures below are with
#: ``gc.collect()`` before each run; the earlier ones without it (0.71 before, and the
#: "two speed modes" of the first tap measurements) were mostly that. With it, 5 s runs,
#: 2 interleaved rounds, ratio per pair to the run without: DDS readers 0.68 [0.59, 0.78];
#: tap 0.52 [0.50, 0.53]; tap without a client 0.75 [0.69, 0.81]; tap with a tick that does
#: nothing (server up, client connected, nothing sent) 0.69 [0.68, 0.71]. The loop's thread
#: used 114-158 us of CPU a step against 82-145 without the view even with the idle tick: the
#: cost is mostly the view being there at all (its thread waking the interpreter lock at the
#: display rate, its participant, the SDK's server and the client on the second core), not
#: the 43 us of CPU a tick takes (0.4% of a core at 100 Hz). Two rounds: the tap-against-DDS
#: difference is not settled, and the bench's own figure moved between 0.57 and 1.06 within
#: half an hour (below). A bare Python thread waking at 100 Hz and doing nothing cost 0.55
#: [0.49, 0.74] in one set of 3 pairs and 0.91 [0.42, 1.01] in the next: the interpreter
#: lock hand-off is the suspect; ``sys.setswitchinterval(0.0005)`` gave 0.83 [0.77, 0.85]
#: against 0.72 [0.66, 0.77] (3 pairs), then 1.03 [0.60, 1.68] against 1.14 [0.79, 1.35]
#: (4 pairs): not adopted.
MEASURED = {
    # dz-bench --only live --repeats 3 (10 s lockstep, per pair), gc.collect() before each.
    # Three invocations in one half hour (13:39, 13:45, 13:46 UTC), same code:
    'ratio_tap': ['0.573 [0.532, 0.659] (without 13,070 [12,810, 15,690] steps/s, with '
                  '8,351 [7,489, 8,435]; client 48 [46, 59] msgs/s)',
                  '1.056 [0.797, 1.117] (without 12,200 [12,140, 14,380], with 12,810 '
                  '[11,470, 13,630]; client 136 [129, 144] msgs/s)',
                  '0.889 [0.619, 0.906] (without 12,850 [12,450, 13,020], with 11,430 '
                  '[7,707, 11,800]; client 114 [89, 144] msgs/s)'],
    'ratio_dds_subscriptions_before': '0.71 [0.62, 0.80] (the lead, issue 16; no gc.collect)',
    'tick_cpu_us': '43 (3 new samples, PMSM scene, unthreaded send)',
    # 10 s realtime PMSM, 2 interleaved pairs: the view subscribes (separate processes).
    'realtime_on_time_ratio': 'without 0.99945, 0.99885; with --live 0.99855, 0.9997',
    # The view in its own process (dz_control.ros.live.shared), 16:05 and 16:08 UTC:
    'ratio_shared_process': ['1.025 [0.839, 1.227] (3 pairs; without 15,366 [11,476, 15,440] '
                             'steps/s, with 14,086 [12,897, 15,832]; client 126 msgs/s)',
                             '0.923 [0.754, 1.131] (5 pairs; without 11,931 [10,587, 13,381],'
                             ' with 12,040 [7,981, 12,649]; client 140 msgs/s)'],
    # Whole-run pairs cannot judge 5% on this guest: identical runs without any view made
    # 11,067-20,967 steps/s, A/A pairs 0.69-1.35 (2026-12-25). dz-bench now judges interleaved
    # windows of one run (dz_control/tools/bench/live_windows.py), median [runs' medians]:
    'ratio_windows': {'push (2 ms), view + client': '0.956, 0.944 (two runs)',
                      'pull, a tap per message, view + client': '0.958 [0.955, 0.960]',
                      'armed one-shot taps, view + client': '0.9985 [0.995, 1.009]',
                      'A/A control': '1.003, 1.004'},
}


class Slot:
    """The newest sample of one stream, written by the loop, read by the view.

    The writer stores a reference (:meth:`put`); the reader compares it with the one it
    took last (:meth:`take`), so neither side writes what the other writes and no sample is
    shown twice.

    Args:
        encode: Makes the CDR bytes of a stored sample (``None``: the sample is the bytes).
    """

    __slots__ = ('value', 'encode', '_taken')

    def __init__(self, encode: Callable[[Any], bytes] | None = None) -> None:
        self.value: Any = None
        self.encode = encode
        self._taken: Any = None

    def put(self, value: Any) -> None:
        """Hold ``value`` (CDR bytes, or what :attr:`encode` takes) as the newest sample."""
        self.value = value

    def put_state(self, stamp_ns: int, position: Sequence[float], velocity: Sequence[float],
                  effort: Sequence[float]) -> None:
        """Hold a joint state by its values (ns, rad or m, rad/s or m/s, N m or N); encoded
        only when shown. The sequences must not change afterwards (the plant's are new
        lists every step)."""
        self.value = (stamp_ns, position, velocity, effort)

    def take(self) -> bytes | None:
        """The newest sample's CDR bytes if it was not taken yet, else ``None``."""
        value = self.value
        if value is None or value is self._taken:
            return None
        self._taken = value
        return value if self.encode is None else self.encode(value)


class LiveTaps:
    """The slots of ``joint_states``, ``drive/command`` and ``controller/analysis`` (relative
    names, as :data:`~dz_control.ros.live.bridge.LIVE_TOPICS`) and how the run feeds them.

    Attributes:
        slots: Relative topic name -> :class:`Slot`.
        mode: ``None`` until the run attached; then ``'tap'`` (in-process nodes feed the
            slots) or ``'dds'`` (the nodes are elsewhere: subscribe).
    """

    def __init__(self) -> None:
        self.slots = {'joint_states': Slot(), 'drive/command': Slot(),
                      'controller/analysis': Slot()}
        self.mode: str | None = None
        self.plant: Any = None     # the in-process plant once attached (its step counter)
        self._hooks: list[tuple[Any, str]] = []
        self._parked: list[tuple[Any, str, Any]] | None = None

    def attach(self, plant: Any = None, controller: Any = None) -> None:
        """Feed the slots from an in-process plant (``PlantNode``) and controller
        (``ControllerNode``); with either missing (separate processes), ask the view to
        subscribe through DDS instead."""
        if plant is None or controller is None:
            self.mode = 'dds'
            return
        n = len(plant.joint_names)
        layout = JointStateLayout(plant.joint_names, n, n, n)
        state = self.slots['joint_states']
        state.encode = lambda v: layout.encode(*v)
        plant.state_tap = state.put_state
        controller.command_tap = self.slots['drive/command'].put
        controller.analysis_tap = self.slots['controller/analysis'].put
        self.plant = plant
        self._hooks = [(plant, 'state_tap'), (controller, 'command_tap'),
                       (controller, 'analysis_tap')]
        self.mode = 'tap'

    def pause(self, paused: bool) -> None:
        """Take the taps off the in-process nodes (``True``: the loop runs as without the view,
        which then has nothing new to show) or put them back (``False``). For ``dz-bench``'s
        interleaved windows (:mod:`dz_control.tools.bench.live`); safe from another thread (an
        attribute store each). Does nothing before :meth:`attach` with nodes."""
        if paused and self._parked is None:
            self._parked = [(obj, name, getattr(obj, name)) for obj, name in self._hooks]
            for obj, name, _ in self._parked:
                setattr(obj, name, None)
        elif not paused and self._parked is not None:
            for obj, name, fn in self._parked:
                setattr(obj, name, fn)
            self._parked = None

    def attach_recorder(self, recorder: Any) -> None:
        """Feed the slots from the run's recorder (``Recorder``) in this process: in realtime
        the plant and the controller are processes of their own, and the recorder already
        receives every state, command and analysis sample. A view of its own subscribing
        through DDS added a reader to each 2 kHz topic, a delivery more for the loop's
        publishers on their shared CPU. Measured on session 8's host, whose loop filled that
        CPU: the on-time ratio fell by 0.018 with a subscribing view (two pairs of 10 s runs)
        and by 0.021-0.032 fed from the recorder (pairs of 3 s runs): there the view's cost is
        any load beside a loop with no CPU to spare, not its readers. Kept for the delivery it
        saves the loop's publishers on a host that has the CPU."""
        self.slots['joint_states'].encode = None  # CDR bytes, as the recorder gets them
        for topic, put in self._recorder_puts().items():
            recorder.taps['/' + topic] = put
        self.mode = 'tap'

    def _recorder_puts(self) -> dict[str, Callable[[bytes], None]]:
        """Relative topic -> what the recorder calls with each message's bytes."""
        return {topic: slot.put for topic, slot in self.slots.items()}

    def rearm(self) -> None:
        """Called by the loop's thread at each housekeeping turn (every 10 ms): nothing to do
        here (these slots take every message; see
        :meth:`~dz_control.ros.live.shared.SharedTaps.rearm`)."""

    def flush(self) -> None:
        """The run ended (the in-process view reads the slots themselves: nothing to do; see
        :class:`~dz_control.ros.live.shared.SharedTaps`)."""
