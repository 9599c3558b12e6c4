"""The drive's command handling and timing, without ROS: which command is applied, when torque
goes off, and how late the loop runs.

* :class:`CommandGate`: validates a command (joint name, one finite voltage), maps its stamp to
  the sample it answers, and decides whether it is applied: in lockstep only the answer to the
  current state; in realtime the newest answer to a published state (older, repeated and
  not-yet-published answers are counted stale). Counts rejected and stale commands. It also
  keeps the drive's **owner**: the first publisher whose valid command is applied; commands of
  any other publisher are counted foreign and never applied, until the owner has sent no
  applied command for ``command_timeout_s`` (then ownership is released and the next applied
  command names the new owner). With a named commander (the plant's ``commander`` parameter,
  :attr:`CommandGate.allowed`) only that node's publishers may own it: first come among them.
* :class:`Watchdog`: torque off after ``timeout_s`` without a valid command, on again when one
  arrives.
* :class:`Histogram`, :class:`TimingStats`: fixed-memory percentiles of tick lateness and
  command latency over a whole run.

All times are integer nanoseconds of a monotonic clock.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from dz_plant.errors import CommandError

__all__ = ['CommandGate', 'Histogram', 'TimingStats', 'Watchdog', 'Window']


class CommandGate:
    """Validation and the apply-or-drop rule of drive commands (see the module docstring).

    Args:
        actuated_name: The only joint name a command may carry.
        period_ns: Sample period (ns); a command's stamp must be a whole number of periods.

    Attributes:
        rejected: Malformed commands (wrong name or length, non-finite voltage).
        stale: Valid commands not applied: off the sample grid, for another step, repeated or
            older than the newest applied one.
        newest_step: The step of the newest command accepted in realtime (-1: none yet).
        foreign: Commands from a publisher other than the owner (never applied).
        owner: The owning publisher's identity (its GID), ``None`` when the drive has none.
        owners: How many times the drive was taken (the first owner, then one per new owner
            after a release).
        allowed: Whether a GID may own the drive (the named commander's publishers, found in
            the ROS graph: :class:`dz_plant.ros.commander.NamedCommander.allows`; ``None``
            from it: the graph has not named the publisher's node yet), or ``None``: anyone,
            first come. A command of any other publisher is foreign, whoever owns the drive.
        unverified: Commands dropped because the graph had not named their publisher's node
            yet (discovery under way; with a named commander only).
    """

    def __init__(self, actuated_name: str, period_ns: int) -> None:
        self.actuated_name = actuated_name
        self.period_ns = int(period_ns)
        self.rejected = 0
        self.stale = 0
        self.newest_step = -1
        self.foreign = 0
        self.owner: bytes | None = None
        self.owners = 0
        self._owner_ns = 0
        self.allowed: Callable[[bytes], bool | None] | None = None
        self.unverified = 0

    def validate(self, names: Sequence[str], efforts: Sequence[float]) -> float:
        """The command's voltage (V).

        Raises:
            CommandError: when the names are not ``[actuated_name]``, there is not exactly one
            effort, or it is not finite (counted in :attr:`rejected`).
        """
        if list(names) != [self.actuated_name]:
            self.rejected += 1
            raise CommandError(f'command names {list(names)} must be [{self.actuated_name!r}]')
        return self.voltage(efforts)

    def voltage(self, efforts: Sequence[float]) -> float:
        """The voltage (V) of a command whose names are known to be ``[actuated_name]`` (read
        through the stream's layout, which matched them): :meth:`validate` without the names.

        Raises:
            CommandError: when there is not exactly one effort or it is not finite (counted in
            :attr:`rejected`).
        """
        if len(efforts) != 1:
            self.rejected += 1
            raise CommandError(f'command must carry 1 voltage in effort, got {len(efforts)}')
        v = float(efforts[0])
        if not math.isfinite(v):
            self.rejected += 1
            raise CommandError(f'command voltage must be finite, got {v}')
        return v

    def step_of(self, stamp_ns: int) -> int | None:
        """The sample index a stamp answers, or ``None`` (counted stale) when it is off the grid."""
        step, rem = divmod(int(stamp_ns), self.period_ns)
        if rem != 0:
            self.stale += 1
            return None
        return step

    def lockstep_accepts(self, step: int, current_step: int) -> bool:
        """Lockstep: only the answer to the current state is applied."""
        if step != current_step:
            self.stale += 1
            return False
        return True

    def realtime_accepts(self, step: int, current_step: int, max_age: int = 1) -> bool:
        """Realtime: the newest fresh answer wins.

        A command answering state ``step`` is fresh at ``current_step`` when it answers one of
        the last ``max_age`` published states (``current_step - max_age < step <=
        current_step``) and is newer than the newest accepted one. An answer to a state not
        published yet answers nothing, and holding it would make every later valid answer look
        old, so it is dropped like an older, repeated or too old one (counted stale).
        """
        if (step <= self.newest_step or step > current_step
                or current_step - step >= max_age):
            self.stale += 1
            return False
        self.newest_step = step
        return True

    def fresh(self, current_step: int, max_age: int) -> bool:
        """Whether the newest accepted command still answers one of the last ``max_age``
        states at ``current_step`` (else it must not be applied any more)."""
        return self.newest_step >= 0 and current_step - self.newest_step < max_age

    def is_foreign(self, publisher: bytes | None, now_ns: int, timeout_s: float) -> bool:
        """Whether a valid command from ``publisher`` must be dropped because another
        publisher owns the drive, or because :attr:`allowed` refuses it (counted in
        :attr:`foreign`).

        An owner without an applied command for ``timeout_s`` (s) up to ``now_ns`` is released
        first. ``publisher=None`` (the message info carried no GID) is not judged: never
        foreign, never an owner.
        """
        if publisher is None:
            return False
        if self.allowed is not None:
            verdict = self.allowed(publisher)
            if verdict is None:  # its node is not named yet: not applied, not foreign
                self.unverified += 1
                return True
            if not verdict:
                self.foreign += 1
                return True
        owner = self.owner
        if owner is None or publisher == owner:
            return False
        if now_ns - self._owner_ns > timeout_s * 1e9:
            self.owner = None  # the owner went away: whoever is applied next owns the drive
            return False
        self.foreign += 1
        return True

    def claim(self, publisher: bytes | None, now_ns: int) -> None:
        """A command of ``publisher`` was applied at ``now_ns``: it owns the drive (or keeps
        it, its silence counted from now)."""
        if publisher is None:
            return
        if publisher != self.owner:
            self.owner = publisher
            self.owners += 1
        self._owner_ns = now_ns

    def restarted(self) -> CommandGate:
        """A new gate (every counter at 0, no newest step) that keeps the owner: a reset
        (plant/reset, dz-run's sample 0) starts the run's figures over, not its commander,
        so that whoever answers the new state 0 first does not take the drive."""
        gate = CommandGate(self.actuated_name, self.period_ns)
        gate.owner, gate._owner_ns = self.owner, self._owner_ns
        gate.allowed = self.allowed
        gate.owners = int(self.owner is not None)
        return gate

    def reset(self) -> None:
        """Forget the newest step (the plant was reset to sample 0); counters are kept."""
        self.newest_step = -1


class Watchdog:
    """Torque off after ``timeout_s`` without a fresh valid command (realtime).

    Args:
        timeout_s: Allowed silence (s).

    Attributes:
        torque_off: The current verdict (True before the first valid command).
        events: Times torque went off after having been on (the first start does not count).
    """

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = float(timeout_s)
        self.last_valid_ns: int | None = None
        self.torque_off = True
        self.events = 0

    def feed(self, now_ns: int) -> None:
        """A fresh valid command was accepted at ``now_ns``."""
        self.last_valid_ns = now_ns

    def check(self, now_ns: int) -> bool:
        """Update :attr:`torque_off` for ``now_ns``; True when it changed."""
        silent = (self.last_valid_ns is None
                  or now_ns - self.last_valid_ns > self.timeout_s * 1e9)
        changed = silent != self.torque_off
        if changed and silent:
            self.events += 1
        self.torque_off = silent
        return changed

    def reset(self) -> None:
        """Start over (plant reset): torque off until the next fresh command, no events."""
        self.last_valid_ns = None
        self.torque_off = True
        self.events = 0


class Window:
    """The last diagnostics period's health: on-time ratio and command latency p99.

    Diagnostics go to WARN when, over the last second, the on-time ratio drops below
    :attr:`MIN_ON_TIME` or latency p99 exceeds one period (the issue's rule).

    The latencies go into a :class:`Histogram` (1 us bins to 2 ms), not a list: the p99 of a
    second's 2,000 latencies through ``np.percentile`` took 250-290 us of C holding the GIL,
    and it ran under the loop's lock, so the tick thread waited for it and for whatever
    preempted the executor meanwhile: the plant's tick was late by 1-2 ms once a second (20 of
    26 such jumps in a 30 s run came with a plant diagnostics message, 2026-12-17). The node
    swaps in a fresh window under its lock (O(1)) and reads the old one's :meth:`figures`
    outside it (``PlantStatus._publish_diagnostics``).
    """

    MIN_ON_TIME = 0.95

    def __init__(self) -> None:
        self.ticks = 0
        self.missed = 0
        self.latency = Histogram()

    def tick(self, missed: bool) -> None:
        """Count a tick, and whether it had no fresh answer to the previous state."""
        self.ticks += 1
        self.missed += bool(missed)

    def skip(self, periods: int) -> None:
        """Count ``periods`` sample periods stepped without a published state (overruns),
        each a period without a fresh answer."""
        self.ticks += periods
        self.missed += periods

    def figures(self) -> tuple[float | None, float | None]:
        """``(on_time_ratio, latency_p99_us)`` of the window (``None`` when empty; the p99 is
        a bin centre, to 1 us below 2 ms)."""
        on_time = 1.0 - self.missed / self.ticks if self.ticks else None
        p99 = self.latency.summary_us()[1] if self.latency.n else None
        return on_time, p99

    def roll(self) -> tuple[float | None, float | None]:
        """:meth:`figures`, then clear."""
        out = self.figures()
        self.ticks = self.missed = 0
        self.latency = Histogram()
        return out


class Histogram:
    """Fixed-memory distribution of durations, plus the exact maximum: 1 us bins below
    :attr:`FINE_US`, :attr:`COARSE_US` bins from there to :attr:`CAP_US`, where it saturates.

    Percentiles over a whole run (a 10-minute soak has 1.2 million ticks) at a constant 32 kB,
    so the node's memory stays flat however long it runs. Why two widths: the summary runs in
    the node's executor thread once a second, holding the GIL, and over 100,000 1-us bins its
    cumulative sum and search took about 3 ms (perf, 2026-12-16): the realtime tick thread
    waited for the GIL behind it, once a second, and a burst of ticks was late. Over 3,960 bins
    it takes about 20 us. Beyond 2 ms (over four periods late) 50 us resolution is plenty.
    """

    FINE_US = 2_000
    COARSE_US = 50
    CAP_US = 100_000
    BINS = FINE_US + (CAP_US - FINE_US) // COARSE_US

    def __init__(self) -> None:
        self.counts = np.zeros(self.BINS, dtype=np.int64)
        self.n = 0
        self.max_ns = 0

    @classmethod
    def bin_of(cls, ns: int) -> int:
        """The bin index of a duration of ``ns`` (negative counts as 0, beyond the cap as the
        last bin)."""
        us = max(ns, 0) // 1000
        if us < cls.FINE_US:
            return us
        return min(cls.FINE_US + (us - cls.FINE_US) // cls.COARSE_US, cls.BINS - 1)

    @classmethod
    def centre_us(cls, i: int) -> float:
        """The centre of bin ``i`` (us)."""
        if i < cls.FINE_US:
            return i + 0.5
        return cls.FINE_US + (i - cls.FINE_US + 0.5) * cls.COARSE_US

    def add(self, ns: int) -> None:
        """Count one duration (ns); negative durations count as 0."""
        self.counts[self.bin_of(ns)] += 1
        self.n += 1
        self.max_ns = max(self.max_ns, ns)

    def capped(self, us: float) -> bool:
        """Whether a percentile ``us`` from :meth:`summary_us` lies in the saturated last bin."""
        return us == us and us >= self.centre_us(self.BINS - 1)

    def summary_us(self) -> tuple[float, float, float]:
        """``(p50, p99, max)`` in microseconds (bin centres); NaN when empty."""
        if not self.n:
            return (math.nan, math.nan, math.nan)
        cdf = np.cumsum(self.counts)
        p50, p99 = (self.centre_us(int(np.searchsorted(cdf, q * self.n))) for q in (0.5, 0.99))
        return (p50, p99, self.max_ns / 1e3)


class SendTimes:
    """The send times of the last :attr:`SIZE` published states, by step: a ring, O(1) per
    state. A dict pruned by sorting its keys every 2,048 states held the realtime tick thread
    for 2.2 ms once a second (ftrace, 2026-12-16), a burst of late ticks each time."""

    SIZE = 4096  # 2 s at 2 kHz: an answer older than that is stale anyway

    def __init__(self) -> None:
        self._steps = [-1] * self.SIZE
        self._ns = [0] * self.SIZE

    def put(self, step: int, ns: int) -> None:
        """Remember that state ``step`` was sent at ``ns``."""
        i = step % self.SIZE
        self._steps[i] = step
        self._ns[i] = ns

    def get(self, step: int) -> int | None:
        """The send time of state ``step``, or ``None`` when unknown or overwritten."""
        i = step % self.SIZE
        return self._ns[i] if self._steps[i] == step else None

    def clear(self) -> None:
        """Forget every send time (a reset)."""
        self._steps = [-1] * self.SIZE


class TimingStats:
    """Timing statistics of a run: tick lateness (jitter), command latency, achieved rate."""

    def __init__(self) -> None:
        self.jitter = Histogram()
        self.latency = Histogram()
        self.first_tick_ns: int | None = None
        self.last_tick_ns = 0
        self.ticks = 0

    def tick(self, now_ns: int, lateness_ns: int) -> None:
        """Count a tick that started at ``now_ns``, ``lateness_ns`` after its deadline."""
        if self.first_tick_ns is None:
            self.first_tick_ns = now_ns
        self.last_tick_ns = now_ns
        self.ticks += 1
        self.jitter.add(lateness_ns)

    def skip(self, periods: int) -> None:
        """Count ``periods`` sample periods stepped without a tick of their own after a stall
        (:mod:`dz_plant.ros.realtime_loop`): in :attr:`ticks` and the rate, not in the jitter
        (the late tick that stepped them carries the lateness)."""
        self.ticks += periods

    def rate_hz(self) -> float:
        """Achieved sample rate (Hz) between the first and the last tick, the periods stepped
        over after a stall included; NaN before two."""
        if self.first_tick_ns is None or self.ticks < 2:
            return math.nan
        return (self.ticks - 1) * 1e9 / (self.last_tick_ns - self.first_tick_ns)
