"""The recorder node: subscribes a list of topics raw (CDR bytes) and writes a rosbag2/MCAP bag.

Nothing is deserialized in the hot path: subscriptions are created with ``raw=True``, the bytes
go straight to :class:`~dz_control.bag.BagWriter`, and the header stamp is read from its fixed
CDR offset (:func:`~dz_control.bag.header_stamp_ns`). Log time is the rmw receive time
(``received_timestamp`` of the message info), publish time the publisher's send time, and the
publisher's sequence number is stored per message; header stamps carry the sample time.

Time: the log time is the rmw receive time (wall clock) whatever ``use_sim_time`` says, unlike
``ros2 bag record --use-sim-time``, which logs the recorder's sim clock. In lockstep the sim
time is already in every header stamp (the plant's ``k dt``, which ``/clock`` repeats and which
is recorded too), while the receive times are the only record of when messages arrived:
dz-analyze's latency (a command's log time minus its state's) and rate figures come from them,
and on sim time both ends of a latency share one stamp (the plant waits for the answer, so its
clock has not moved). A sim clock fed by ``TimeSource`` would also be coarse: updated once per
10 ms housekeeping turn, the messages of about 120 steps would share each log time at 12,000
steps/s. And the chunk flush (``chunk_interval_s``) and ``split_duration_s`` run on the wall
clock. With ``use_sim_time: true`` (dz-run sets it in lockstep) the node's own clock is sim
time; its timers run on the steady clock, so the bag is flushed on schedule when sim time
stops.

Loss accounting, reported at :meth:`Recorder.close` (log and ``metadata.yaml`` custom_data
``dz_servo.recorder``):

* ``sequence_gaps``: messages missing between consecutive publisher sequence numbers, i.e. lost
  between the publisher and the bag (only for topics with a single publisher, as the message info
  does not say which publisher sent a message);
* ``stamp_gaps``: missing sample stamps on the periodic topics (``periodic_topics`` at
  ``rate_hz``): samples the recorder never saw, whether lost or never sent;
* ``duplicates`` and ``resets`` (stamp repeated or going back, e.g. the plant's ``~/reset``).

Composable: :class:`Recorder` is a plain :class:`rclpy.node.Node`; add it to the executor of a
run before the plant starts, wait for :meth:`Recorder.all_matched`, and call
:meth:`Recorder.close` when done (then ``destroy_node``).
"""
from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import rclpy
import yaml
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from dz_control.bag import BagError, BagWriter, header_stamp_ns, typestore
from dz_control.errors import RecordingError
from dz_control.ros.record_params import declare_recorder_parameters
from dz_control.ros.record_topics import (
    TopicStats,
    final_statuses,
    message_class,
    to_rosbags_qos,
)
from dz_plant.errors import ParameterError, report_error
from dz_plant.ros.executable import handle_help, init_ros, spin_until
from dz_plant.ros.params import SchemaNode
from dz_plant.ros.take import take_all
from dz_plant.signals import as_error, atomic, defer_signals, stop_code

__all__ = ['DEFAULT_TOPICS', 'KNOWN_TYPES', 'Recorder', 'TopicStats', 'main']

DEFAULT_TOPICS = ('joint_states', 'drive/command', 'controller/analysis', 'diagnostics',
                  '/clock', '/parameter_events')
#: Types of the project's topics (interfaces.md), so they are subscribed at construction,
#: before the plant publishes its first state, instead of after graph discovery.
KNOWN_TYPES = {
    'joint_states': 'sensor_msgs/msg/JointState',
    'drive/command': 'sensor_msgs/msg/JointState',
    'controller/analysis': 'sensor_msgs/msg/JointState',
    'diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/parameter_events': 'rcl_interfaces/msg/ParameterEvent',
}
_PERIODIC = ('joint_states', 'drive/command', 'controller/analysis')
_STAMPED_FIRST = ('std_msgs/msg/Header', 'builtin_interfaces/msg/Time')


class Recorder(SchemaNode):
    """Record topics into a rosbag2/MCAP bag (see the module docstring).

    Parameters (ROS): ``topics`` (names, or ``name:pkg/msg/Type``; unknown types are found by
    graph discovery), ``output_dir`` (parent directory, default ``bags``), ``bag_name`` (default
    ``recording-<UTC time>``), ``param_files`` (files embedded in custom_data),
    ``periodic_topics`` and ``rate_hz`` (stamp gap check; ``rate_hz = 0`` infers the period from
    the first two stamps), ``queue_depth``, ``chunk_interval_s``, ``chunk_size``,
    ``compression``, ``split_duration_s``, ``split_size_mb``, ``drain_max`` (messages taken per
    callback beyond the first, 0 = one per callback), ``duration_s`` (for ``main``: stop
    after this much wall time, 0 = until a signal), ``record_from_reset`` (record each
    periodic topic from its first message after the plant's ``~/reset``: dz-run's realtime
    sample 0).

    Args:
        node_name: Node name (default ``recorder``).
        parameter_overrides: Mapping or rclpy ``Parameter`` list.
        **kwargs: Passed to :class:`rclpy.node.Node` (e.g. ``context=``).

    Raises:
        ParameterError: A parameter is invalid; the message names it.
        BagError: The bag directory exists or cannot be created.
    """

    def __init__(self, node_name: str = 'recorder',
                 parameter_overrides: Mapping[str, Any] | list[Any] | None = None,
                 **kwargs: Any) -> None:
        super().__init__(node_name, parameter_overrides=parameter_overrides, **kwargs)
        p = declare_recorder_parameters(self, DEFAULT_TOPICS, _PERIODIC)
        self.duration_s = float(p['duration_s'])
        self.bag_path = Path(p['output_dir']) / (
            p['bag_name'] or f'recording-{datetime.now(UTC):%Y%m%dT%H%M%SZ}')
        custom = {'dz_servo.recorder_parameters': yaml.safe_dump(p, sort_keys=True)}
        for name in p['param_files']:
            try:
                custom[f'dz_servo.params.{Path(name).name}'] = Path(name).read_text()
            except OSError as err:
                raise ParameterError(f'param_files: cannot read {name!r}: {err}') from None
        self.bag = BagWriter(self.bag_path, chunk_size=int(p['chunk_size']),
                             chunk_interval_s=float(p['chunk_interval_s']),
                             compression=str(p['compression']),
                             split_duration_s=float(p['split_duration_s']),
                             split_size_bytes=int(float(p['split_size_mb']) * 1e6),
                             custom_data=custom)
        self._rate_hz = float(p['rate_hz'])
        self._depth = int(p['queue_depth'])
        self._drain = int(p['drain_max'])
        self._from_reset = bool(p['record_from_reset'])
        self._periodic = {self.resolve_topic_name(t) for t in p['periodic_topics']}
        self._lock = threading.Lock()
        #: Names of the diagnostic statuses recorded with ``final: true`` (a node's counters
        #: of its whole run): dz-run waits for the plant's and the controller's before closing.
        self.finals: set[str] = set()
        self.stats: dict[str, TopicStats] = {}
        self._subs: dict[str, Any] = {}
        self._fed: set[str] = set()   # topics handed over by add_fed_topic, not subscribed
        self._pending: list[str] = []
        self._closed = False
        #: Absolute topic -> callable given each message's CDR bytes as it is written: the live
        #: view beside a realtime run (:meth:`~dz_control.ros.live.tap.LiveTaps.attach_recorder`)
        #: reads what this recorder already receives, instead of subscribing to the loop again.
        self.taps: dict[str, Callable[[bytes], None]] = {}
        self.error: str | None = None  # set when the bag could not be written (disk full...)
        self._report: dict[str, Any] | None = None
        for entry in p['topics']:
            name, _, msgtype = entry.partition(':')
            msgtype = msgtype or KNOWN_TYPES.get(name, '')
            full = self.resolve_topic_name(name)
            if msgtype:
                self._subscribe(full, msgtype)
            else:
                self._pending.append(full)
        period = float(p['chunk_interval_s']) / 2
        steady = Clock(clock_type=ClockType.STEADY_TIME)  # see "Time" in the module docstring
        self._flush_timer = self.create_timer(period, self._on_flush_timer, clock=steady)
        self._discovery_timer = (self.create_timer(0.2, self._discover, clock=steady)
                                 if self._pending else None)
        self.get_logger().info(f'recording {sorted(self.stats) + self._pending} to '
                               f'{self.bag_path}')

    # -- subscriptions ---------------------------------------------------------------------
    def _subscribe(self, topic: str, msgtype: str) -> None:
        if topic in self.stats:
            return
        cls = message_class(msgtype)
        if msgtype not in typestore().fielddefs:
            raise ParameterError(f'topics: {msgtype!r} is not in the Jazzy typestore')
        publishers = self.get_publishers_info_by_topic(topic)
        # Best effort only when every known publisher is best effort: a reliable subscription
        # would not match them, and a best-effort one could drop samples of reliable ones.
        best_effort = bool(publishers) and all(
            i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in publishers)
        transient = bool(publishers) and all(
            i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in publishers)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self._depth,
                         reliability=(ReliabilityPolicy.BEST_EFFORT if best_effort
                                      else ReliabilityPolicy.RELIABLE),
                         durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient
                                     else DurabilityPolicy.VOLATILE),
                         liveliness=LivelinessPolicy.AUTOMATIC)
        stats = self._new_stats(topic, msgtype)
        sub = self.create_subscription(
            cls, topic, lambda data, info, s=stats: self._on_message(s, data, info), qos,
            raw=True)
        self._subs[topic] = sub
        stats._sub = sub

    def add_fed_topic(self, topic: str, msgtype: str) -> Callable[[int, int, bytes], None]:
        """Record ``topic`` from messages handed over by the caller instead of a subscription
        (a realtime run's rings, dz_plant/record_ring.py: no DDS delivery to this process).

        Returns:
            ``write(sequence, time_ns, data)``: writes one message with ``time_ns`` as its log
            and publish time and ``sequence`` as its publisher sequence number (gaps in it are
            counted as losses, as for a subscription).

        Raises:
            ParameterError: the topic is already subscribed, or ``msgtype`` is unknown.
        """
        full = self.resolve_topic_name(topic)
        if full in self.stats:
            raise ParameterError(f'{full} is already recorded from a subscription')
        if msgtype not in typestore().fielddefs:
            raise ParameterError(f'{msgtype!r} is not in the Jazzy typestore')
        stats = self._new_stats(full, msgtype)
        self._fed.add(full)

        def write(seq: int, time_ns: int, data: bytes) -> None:
            tap = self.taps.get(full)
            if tap is not None:
                tap(data)
            self._write(stats, data, {'received_timestamp': time_ns,
                                      'source_timestamp': time_ns,
                                      'publication_sequence_number': seq})
        return write

    def _new_stats(self, topic: str, msgtype: str) -> TopicStats:
        fields = typestore().fielddefs[msgtype][1]
        stats = TopicStats(topic, msgtype)
        stats._stamped = bool(fields) and fields[0][1][1] in _STAMPED_FIRST
        stats._periodic = stats._stamped and topic in self._periodic
        # record_from_reset: a periodic topic is recorded from its first message after the
        # plant's ~/reset (its stamp goes back); dz-run starts a realtime run's sample 0 so.
        stats._waiting = stats._periodic and self._from_reset
        if self._rate_hz > 0:
            stats._period_ns = round(1e9 / self._rate_hz)
        self.stats[topic] = stats
        return stats

    def _discover(self) -> None:
        if not self._pending:
            return
        types = dict(self.get_topic_names_and_types())
        for topic in list(self._pending):
            if types.get(topic):
                try:
                    self._subscribe(topic, types[topic][0])
                except ParameterError as err:
                    self.get_logger().error(f'not recording {topic}: {err}')
                self._pending.remove(topic)

    def _register(self, stats: TopicStats) -> None:
        """Add the topic to the bag with the offered QoS of its publishers (first message)."""
        infos = self.get_publishers_info_by_topic(stats.topic)
        stats.publishers = len(infos)
        qos = [to_rosbags_qos(i.qos_profile) for i in infos]
        stats._topic_id = self.bag.add_topic(stats.topic, stats.msgtype, qos=qos)

    # -- hot path --------------------------------------------------------------------------
    def _on_message(self, stats: TopicStats, data: bytes, info: Mapping[str, int]) -> None:
        tap = self.taps.get(stats.topic)
        if tap is not None:
            tap(data)
        self._write(stats, data, info)
        # Drain what else is queued on this subscription in the same callback: an executor
        # round trip costs ~100 us in rclpy, ten times the write, so without this the recorder
        # falls behind at ~8k msg/s (measured; see bags/README.md).
        for data, info in take_all(stats._sub, self._drain):
            if tap is not None:
                tap(data)
            self._write(stats, data, info)

    def _write(self, stats: TopicStats, data: bytes, info: Mapping[str, int]) -> None:
        log_time = info.get('received_timestamp') or time.time_ns()
        seq = int(info.get('publication_sequence_number') or 0)
        with self._lock:
            if self._closed:
                return
            if stats._waiting and len(data) >= 12:
                stamp = header_stamp_ns(data)
                if stats._pre_last < 0 or stamp >= stats._pre_last:
                    stats._pre_last = stamp  # before the reset: not part of the run
                    stats.discarded += 1
                    stats._last_seq = seq or stats._last_seq
                    return
                stats._waiting = False
            if not stats._topic_id:
                self._register(stats)
            # Sequence numbers are per publisher and the message info carries no publisher
            # id: counted on the one-publisher streams only (diagnostics has a publisher
            # per node, and one that joined after registration read as 12 false gaps).
            if seq and stats.publishers == 1 and (stats._periodic or stats.topic == '/clock'):
                if stats._last_seq >= 0 and seq > stats._last_seq + 1:
                    stats.sequence_gaps += seq - stats._last_seq - 1
                stats._last_seq = seq
            if stats._stamped and len(data) >= 12:
                self._check_stamp(stats, data)
            stats.received += 1
            try:
                # A stop signal raised inside the write left a half-written chunk: the bag's
                # summary listed 63,170 messages and 62,589 could be read (SIGINT to dz-run).
                with atomic():
                    self.bag.write(stats._topic_id, log_time, data,
                                   publish_time=info.get('source_timestamp') or log_time,
                                   sequence=seq)
            except OSError as err:
                stats.received -= 1
                raise self._write_failed(err) from None
            if stats.msgtype == 'diagnostic_msgs/msg/DiagnosticArray':
                self.finals.update(final_statuses(data))

    def _write_failed(self, err: OSError) -> RecordingError:
        """Stop recording after a failed write (disk full, I/O error): say so, loudly, once."""
        self._closed = True
        self.error = (f'cannot write the bag {self.bag_path}: {err}; recording stopped, the bag '
                      'keeps the messages up to its last complete chunk (BagReader recovers them)')
        self.get_logger().error(self.error)
        return RecordingError(self.error)

    @staticmethod
    def _check_stamp(stats: TopicStats, data: bytes) -> None:
        stamp = header_stamp_ns(data)
        last = stats.last_stamp
        if last < 0:
            stats.first_stamp = stamp
        elif stamp == last:
            stats.duplicates += 1
        elif stamp < last:
            stats.resets += 1
        elif stats._periodic:
            if not stats._period_ns:
                stats._period_ns = stamp - last  # rate_hz = 0: first interval is the period
            else:
                # round(): tolerate stamps that jitter by less than half a period.
                missing = round((stamp - last) / stats._period_ns) - 1
                if missing > 0:
                    stats.stamp_gaps += missing
        stats.last_stamp = stamp

    def _on_flush_timer(self) -> None:
        with self._lock:
            if not self._closed:
                try:
                    with atomic():  # a chunk is written whole or not at all
                        self.bag.flush_if_stale(time.time_ns())
                except OSError as err:
                    raise self._write_failed(err) from None

    # -- run control -----------------------------------------------------------------------
    def matched(self) -> dict[str, int]:
        """Publishers matched per subscribed topic (for a run to wait before starting)."""
        return {t: s.get_publisher_count() for t, s in self._subs.items()}

    def saw_traffic(self) -> bool:
        """True when every periodic topic recorded has carried a message (kept or not)."""
        periodic = [self.stats[t] for t in sorted(self._periodic & (set(self._subs) | self._fed))]
        return all(st.received or st.discarded for st in periodic)

    def all_matched(self, topics: Sequence[str] | None = None) -> bool:
        """True when every topic of ``topics`` has a publisher.

        Default: the periodic topics that are recorded (the ones a lockstep run must not miss).
        """
        counts = {**self.matched(), **dict.fromkeys(self._fed, 1)}  # fed: nothing to match
        wanted = ([self.resolve_topic_name(t) for t in topics] if topics is not None
                  else sorted(self._periodic & set(self._subs)))
        return all(counts.get(t, 0) > 0 for t in wanted)

    @property
    def received(self) -> dict[str, int]:
        """Messages written per topic so far."""
        return {t: s.received for t, s in self.stats.items()}

    def report(self) -> dict[str, Any]:
        """Per-topic counters and the total loss (see the module docstring)."""
        topics = {t: s.summary() for t, s in sorted(self.stats.items())}
        return {
            'bag': str(self.bag_path),
            'topics': topics,
            'not_discovered': list(self._pending),
            'sequence_gaps': sum(s.sequence_gaps for s in self.stats.values()),
            'stamp_gaps': sum(s.stamp_gaps for s in self.stats.values()),
        }

    def close(self) -> dict[str, Any]:
        """Stop recording, write the loss report into the bag, close it. Idempotent.

        Returns:
            :meth:`report` as written to ``metadata.yaml`` custom_data ``dz_servo.recorder``.
        """
        with self._lock:
            if self._closed and self._report is not None:
                return self._report
            if self.error is not None:
                # Closing would write the summary onto the same full or failed disk: leave the
                # file as the failed write left it (readable up to its last chunk), report.
                self._report = {**self.report(), 'error': self.error}
                return self._report
            self._closed = True
            for stats in self.stats.values():
                if not stats._topic_id:  # subscribed but silent: still listed, with 0
                    try:
                        self._register(stats)
                    except Exception:  # noqa: BLE001 (graph gone at shutdown: keep the bag)
                        stats._topic_id = self.bag.add_topic(stats.topic, stats.msgtype)
            report = self.report()
            self.bag.set_custom_data('dz_servo.recorder', yaml.safe_dump(report, sort_keys=False))
            self.bag.close()
            self._report = report
        lost = report['sequence_gaps'] + report['stamp_gaps']
        counts = ', '.join(f'{t}={s["received"]}' for t, s in report['topics'].items())
        log = self.get_logger()
        msg = f'closed {self.bag_path}: {counts}'
        if lost or report['not_discovered']:
            log.warning(f'{msg}; LOSS: {report["sequence_gaps"]} sequence gap(s), '
                        f'{report["stamp_gaps"]} missing stamp(s), '
                        f'never seen: {report["not_discovered"]}')
        else:
            log.info(f'{msg}; no gaps')
        return report

    def destroy_node(self) -> None:
        """Close the bag (if still open) before the subscriptions go away."""
        self.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Executable ``record`` / ``dz-record``: record until SIGINT/SIGTERM or ``duration_s``.

    Returns:
        0 after ``duration_s``, 1 when the bag could not be written, 2 on invalid parameters,
        130 / 143 when SIGINT / SIGTERM stopped it (the bag closed either way).
    """
    if handle_help(args, 'dz-record', 'record', __doc__, extra='Parameters: topics, output_dir, '
                   'bag_name, duration_s (0 = until a signal), param_files, compression...'):
        return 0
    try:
        init_ros(args)
        node = Recorder()
    except (ParameterError, BagError, KeyboardInterrupt) as err:
        rclpy.try_shutdown()
        return report_error('record', as_error(err))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    end = time.monotonic() + node.duration_s if node.duration_s > 0 else float('inf')
    stopped = 0
    try:
        spin_until(executor, lambda: time.monotonic() >= end, turn_s=0.05)
    except KeyboardInterrupt as err:  # SIGINT / SIGTERM (dz_plant.signals): 130 / 143
        stopped = stop_code(err)
    except ExternalShutdownException:
        pass
    except RecordingError as err:
        report_error('record', err)
    finally:
        defer_signals()  # the bag is closed whatever arrives now
        node.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return 1 if node.error else stopped


if __name__ == '__main__':
    sys.exit(main())
