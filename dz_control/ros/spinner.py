"""A direct-take spinner for in-process closed loops.

rclpy's executors rebuild a wait set for every callback they dispatch; in a 2 kHz ping-pong that
costs more than the physics and the control law together (profiled: about 60% of a lockstep
run with ``SingleThreadedExecutor``). :class:`DirectSpinner` instead polls the hot
subscriptions with ``take_message`` (the same call the executor makes after its wait) and runs
their callbacks in this thread; everything else (services, timers, parameter events) is served
by a regular executor every ``housekeeping_s``. Messages still go through the middleware, so
what a bag or another process sees is unchanged.

When nothing arrives for ``idle_after_s`` it blocks in an rcl wait set on just the hot
subscriptions (up to the next housekeeping turn), so an idle or stalled loop does not burn a
core, and a message still wakes it at once.

**Sim time.** A node with ``use_sim_time: true`` has an rclpy ``TimeSource`` subscription to
``/clock`` (depth 1, best effort: only the newest tick is kept). It is never hot
(:func:`hot_subscriptions` leaves it out even when ``clock`` is asked for): in lockstep the
plant publishes one ``/clock`` a step, and taking it every step in Python cost about 10 us per
node per step (:func:`dz_control.ros.probes.clock_cost_us`, least of 60 blocks: 3.1 us/step
with no node on sim time, 22.6 with two taken every step, 5.0 with two taken once a turn;
whole lockstep runs made about 25% fewer steps/s). Instead each housekeeping turn takes the
newest ``/clock`` of every such node and sets its clock, right before the executor's turn, so
the timers and services that turn runs read the sim time of the last step published (in one
process nothing is published between the take and the turn). What is left, about 1 us per
node per step, is the middleware delivering each ``/clock`` to the node's reader.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from contextlib import ExitStack
from typing import Any

from rclpy.executors import Executor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription
from rclpy.time_source import TimeSource

from dz_plant.ros.take import take, wait_for_data

__all__ = ['REALTIME_NAP_S', 'DirectSpinner', 'hot_subscriptions', 'time_source_subscriptions',
           'due_timers', 'services_ready']

#: How long dz-run's recorder sleeps between drains beside a realtime loop (s). Busy-polling,
#: dz-run held a whole CPU (100%) beside a 2 kHz loop, and with both virtual CPUs busy the host
#: took the loop's CPU away for 1-2.5 ms several times a second (a bare 2 kHz sleep loop: 0 ticks
#: over 1 ms late in 10 s with the other CPU idle, 7-41 with it spinning; 2026-12-16). Napping
#: 2 ms it takes 21-25%, and the readers' 10,000-deep queues hold 2 ms many times over (0
#: sequence gaps in 40,001 states and 39,995 commands, 20 s runs).
REALTIME_NAP_S = 0.002


def _is_time_source(sub: Subscription) -> bool:
    """True for the ``/clock`` subscription rclpy's ``TimeSource`` made (``use_sim_time``)."""
    return isinstance(getattr(sub.callback, '__self__', None), TimeSource)


def hot_subscriptions(nodes: Iterable[Any], topics: Iterable[str]) -> list[Subscription]:
    """The subscriptions of ``nodes`` whose resolved topic name ends with one of ``topics``,
    except the ``TimeSource`` ones (served each housekeeping turn; see the module docstring)."""
    wanted = tuple('/' + t.lstrip('/') for t in topics)
    return [s for n in nodes for s in n.subscriptions
            if s.topic_name.endswith(wanted) and not _is_time_source(s)]


def due_timers(nodes: Iterable[Any]) -> list[Any]:
    """The timers of ``nodes`` that are due (not canceled)."""
    due = []
    for node in nodes:
        for timer in node.timers:
            with timer.handle:
                if timer.handle.is_timer_ready():
                    due.append(timer)
    return due


def services_ready(nodes: Iterable[Any], waitsets: dict[int, Any]) -> bool:
    """Whether a service of ``nodes`` has a request waiting (a bare rcl wait set polled with no
    timeout; ``waitsets`` keeps it between calls, by service count). About 120 us for a
    node's seven parameter services, against 560 us for an empty executor turn."""
    nodes = list(nodes)
    services = [srv for node in nodes for srv in node.services]
    if not services:
        return False
    context = nodes[0].context
    waitset = waitsets.get(len(services))
    if waitset is None:
        waitset = waitsets[len(services)] = _rclpy.WaitSet(0, 0, 0, 0, len(services), 0,
                                                            context.handle)
    with ExitStack() as held:
        held.enter_context(context.handle)
        waitset.clear_entities()
        for srv in services:
            held.enter_context(srv.handle)
            waitset.add_service(srv.handle)
        waitset.wait(0)
        return bool(waitset.get_ready_entities('service'))


def time_source_subscriptions(nodes: Iterable[Any]) -> list[Subscription]:
    """The ``/clock`` subscriptions of the ``TimeSource`` of ``nodes`` (those on sim time)."""
    return [s for n in nodes for s in n.subscriptions if _is_time_source(s)]


class DirectSpinner:
    """Poll subscriptions directly; serve the rest of the nodes through ``executor``.

    Args:
        executor: An executor holding all the nodes (for services, timers, parameters).
        subscriptions: The hot subscriptions to poll.
        housekeeping_s: How often the executor gets a non-blocking turn (s).
        idle_after_s: Busy-poll this long after the last message before blocking (s); 0 blocks
            as soon as a round finds nothing (lowest CPU, a few tens of us more latency).
        nap_s: When > 0, a round that finds nothing sleeps this long instead (s), and the next
            round drains what queued meanwhile: for a reader that only stores (the recorder
            beside a realtime loop), whose log time is the middleware's receive time, not the
            take's. Blocking woke dz-run at every message of a 2 kHz loop, and busy-polling
            held a whole CPU (see :data:`REALTIME_NAP_S`).
        pollers: Called every round as the subscriptions are taken; each returns how many
            messages it handed over (dz-run's record rings, :mod:`~dz_control.ros.ring_feed`).
        wait: Called as ``wait(timeout_ns)`` to block instead of the subscriptions' wait set
            (the realtime controller on the loop link, dz_plant/loop_link.py: its states
            come through a pipe, and its pollers read it).
        housekeepers: Called at each housekeeping turn, in this thread, before the executor's
            turn (the live view's taps re-arm there: :meth:`~dz_control.ros.live.shared.
            SharedTaps.rearm`).
        only_when_ready: Each housekeeping turn, call the due timers' callbacks directly and
            give the executor a turn only when a service has a request (:func:`due_timers`,
            :func:`services_ready`); timer callbacks must then take no argument. For the realtime
            controller, whose turns hold the loop's shared CPU above the plant's tick: an
            empty ``spin_once`` costs about 560 us there (p50 of 200), and the plant's
            ticks were late by 1-2 ms at each turn that also ran the 1 Hz diagnostics.
    """

    def __init__(self, executor: Executor, subscriptions: list[Subscription],
                 housekeeping_s: float = 0.01, idle_after_s: float = 2e-3,
                 nap_s: float = 0.0, pollers: Sequence[Callable[[], int]] = (),
                 wait: Callable[[int], Any] | None = None,
                 only_when_ready: bool = False,
                 housekeepers: Sequence[Callable[[], None]] = ()) -> None:
        self.pollers = list(pollers)
        self.housekeepers = list(housekeepers)
        self.only_when_ready = only_when_ready
        self.turns = 0   # executor turns given
        self._ready_waitsets: dict[int, Any] = {}
        self._wait = wait
        self.executor = executor
        self.subscriptions = subscriptions
        self.housekeeping_ns = int(housekeeping_s * 1e9)
        self.idle_after_ns = int(idle_after_s * 1e9)
        self.nap_s = float(nap_s)
        self.taken = 0
        self._context = executor.context
        self._wait_set = _rclpy.WaitSet(len(subscriptions), 0, 0, 0, 0, 0,
                                        self._context.handle)

    def _block(self, timeout_ns: int) -> None:
        """Wait until a hot subscription has data (or ``wait`` returns) or ``timeout_ns``
        passes."""
        if self._wait is not None:
            self._wait(timeout_ns)
            return
        wait_for_data(self._context, self._wait_set, self.subscriptions, timeout_ns)

    def update_clocks(self) -> int:
        """Take the newest ``/clock`` of every node on sim time and set its clock; returns how
        many were set. Looked up each turn: ``use_sim_time`` can be switched on live."""
        n = 0
        for sub in time_source_subscriptions(self.executor.get_nodes()):
            taken = take(sub)
            if taken is not None:
                sub.callback(taken[0])
                n += 1
        return n

    def _serve_ready(self) -> None:
        """The turn of ``only_when_ready``: call the due timers' callbacks here (an executor
        turn for the controller's 1 Hz watchdog cost 560 us more than its callback), and give
        the executor a turn only when a service has a request."""
        self.update_clocks()   # as the full turn does, for a node on sim time
        nodes = self.executor.get_nodes()
        for timer in due_timers(nodes):
            with timer.handle:
                timer.handle.call_timer()   # what the executor does before the callback
            timer.callback()
        if services_ready(nodes, self._ready_waitsets):
            self.executor.spin_once(timeout_sec=0.0)
            self.turns += 1

    def _poll_once(self) -> int:
        n = 0
        for poll in self.pollers:
            n += poll()
        for sub in self.subscriptions:
            taken = take(sub)
            if taken is not None:
                if sub._callback_type is Subscription.CallbackType.MessageOnly:
                    sub.callback(taken[0])
                else:
                    sub.callback(*taken)
                n += 1
        return n

    def spin_until(self, done: Callable[[], bool], check: Callable[[], None] | None = None,
                   check_every_s: float = 0.05) -> None:
        """Poll until ``done()``; call ``check()`` (which may raise) every ``check_every_s``."""
        now = time.monotonic_ns()
        next_house = now + self.housekeeping_ns
        next_check = now + int(check_every_s * 1e9)
        last_activity = now
        while not done():
            n = self._poll_once()
            now = time.monotonic_ns()
            if n:
                self.taken += n
                last_activity = now
            elif self.nap_s > 0:
                time.sleep(self.nap_s)
            # With idle_after_s = 0 this blocks after a message too (the wait returns at once
            # when more is queued): the empty take that followed each message cost the
            # realtime controller about 20 us of its 230 a state (measured 2026-12-17).
            if not self.nap_s and now - last_activity >= self.idle_after_ns:
                self._block(max(0, min(next_house - now, 1_000_000)))
            if now >= next_house:
                for keep in self.housekeepers:
                    keep()
                if self.only_when_ready:
                    self._serve_ready()
                else:
                    self.update_clocks()
                    self.executor.spin_once(timeout_sec=0.0)
                    self.turns += 1
                next_house = time.monotonic_ns() + self.housekeeping_ns
            if check is not None and now >= next_check:
                check()
                next_check = now + int(check_every_s * 1e9)
