"""Writing rosbag2 bags (MCAP storage, ``metadata.yaml`` version 9) from serialized CDR messages.

Why the ``mcap`` library and not ``rosbags.rosbag2.Writer``: both write the same rosbag2 layout
(``ros2`` profile, ``ros2msg`` schemas with dependencies, ``cdr`` channels with
``offered_qos_profiles``, zstd chunks, message and chunk indexes, statistics, summary), but the
rosbags MCAP writer (0.11.9) closes a chunk only every 1 MiB of uncompressed data and has no flush,
writes no CRCs, and sets publish time = log time without publisher sequence numbers. A killed
recorder would then lose up to ~1 s at 2 kHz with no way to check what survived. The ``mcap``
writer lets us close chunks on a log-time interval (:attr:`BagWriter.chunk_interval_ns`), flush
them to the OS, store CRCs, the publisher's sequence number and its send time. ``metadata.yaml``
(version 9) is written here in the layout of rosbag2 Jazzy (the same fields as rosbags' writer,
whose QoS dumper we reuse); rosbags' typestore supplies the message definitions and RIHS01 hashes.
"""
from __future__ import annotations

import io
import threading
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Mapping, Sequence

import yaml
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9

from dz_control.bag.common import (DEFAULT_CHUNK_INTERVAL_S, DEFAULT_CHUNK_SIZE, DZ_METADATA,
                                   METADATA_VERSION, qos_yaml, typestore)
from dz_control.errors import BagError

__all__ = ['BagWriter']


@dataclass
class _Topic:
    """A registered topic; ``count`` is the number of messages written (all files)."""

    name: str
    msgtype: str
    qos: tuple[Qos, ...]
    msgdef: str
    rihs01: str
    count: int = 0


@dataclass
class _FileStats:
    """One MCAP file of the bag: first and last log time (ns) and message count."""

    path: Path
    start: int = 2**63 - 1
    end: int = 0
    count: int = 0


class BagWriter:
    """Write a rosbag2 bag (MCAP storage, metadata version 9) from serialized CDR messages.

    Thread-safe (one lock around each call), so a multi-threaded executor may call
    :meth:`write` from several callbacks.

    Args:
        path: Bag directory to create; must not exist.
        chunk_size: Uncompressed bytes after which a chunk is closed.
        chunk_interval_s: Log time (s) after which a chunk is closed, and after which
            :meth:`flush_if_stale` closes a pending chunk; bounds the data lost by a kill.
        compression: 'zstd', 'lz4' or 'none' (chunk compression).
        split_duration_s: Start a new file after this much log time (s); 0 disables.
        split_size_bytes: Start a new file after about this many bytes; 0 disables.
        custom_data: String key/values for ``metadata.yaml`` ``custom_data``; also written as an
            MCAP metadata record at open, so a bag whose recorder was killed still has them.

    Raises:
        BagError: The directory exists or cannot be created.
    """

    def __init__(self, path: str | Path, *, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 chunk_interval_s: float = DEFAULT_CHUNK_INTERVAL_S, compression: str = 'zstd',
                 split_duration_s: float = 0.0, split_size_bytes: int = 0,
                 custom_data: Mapping[str, str] | None = None) -> None:
        self.path = Path(path)
        kinds = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                 'none': CompressionType.NONE}
        if compression not in kinds:
            raise BagError(f'compression must be one of {sorted(kinds)}, got {compression!r}')
        if chunk_size <= 0 or chunk_interval_s <= 0:
            raise BagError(f'chunk_size and chunk_interval_s must be > 0, got {chunk_size}, '
                           f'{chunk_interval_s}')
        if split_duration_s < 0 or split_size_bytes < 0:
            raise BagError('split_duration_s and split_size_bytes must be >= 0')
        try:
            self.path.mkdir(parents=True, exist_ok=False)
        except FileExistsError:
            raise BagError(f'{self.path} exists already; choose a new bag directory') from None
        except OSError as err:
            raise BagError(f'Cannot create bag directory {self.path}: {err}') from None
        self.compression = compression
        self._compression = kinds[compression]
        self.chunk_size = int(chunk_size)
        self.chunk_interval_ns = int(chunk_interval_s * 1e9)
        self.split_duration_ns = int(split_duration_s * 1e9)
        self.split_size_bytes = int(split_size_bytes)
        self.custom_data: dict[str, str] = {}
        for key, value in (custom_data or {}).items():
            self.set_custom_data(key, value)
        self._topics: list[_Topic] = []
        self._files: list[_FileStats] = []
        self._lock = threading.Lock()
        self._stream: io.BufferedWriter | None = None
        self._mcap: McapWriter | None = None
        self._chunk_first_log = -1
        self._closed = False
        self._open_file()

    # -- public API ------------------------------------------------------------------------

    def set_custom_data(self, key: str, value: str) -> None:
        """Set a ``custom_data`` entry of ``metadata.yaml`` (written at :meth:`close`)."""
        if not isinstance(key, str) or not isinstance(value, str):
            raise BagError(f'custom_data needs str keys and values, got {key!r}: {type(value)}')
        self.custom_data[key] = value

    def add_topic(self, topic: str, msgtype: str, *, qos: Sequence[Qos] = (),
                  msgdef: str | None = None, rihs01: str | None = None) -> int:
        """Register a topic; returns the id to pass to :meth:`write`.

        Args:
            topic: Fully qualified topic name, e.g. '/joint_states'.
            msgtype: ROS 2 type name, e.g. 'sensor_msgs/msg/JointState'.
            qos: The publishers' offered QoS profiles.
            msgdef: ros2msg text with dependencies; from the Jazzy typestore when omitted.
            rihs01: Type hash; from the typestore when omitted.

        Raises:
            BagError: Unknown type without msgdef, or topic registered twice.
        """
        if msgdef is None or rihs01 is None:
            store = typestore()
            if msgtype not in store.fielddefs:
                raise BagError(f'Message type {msgtype!r} of topic {topic!r} is not in the Jazzy '
                               'typestore; pass msgdef= and rihs01=')
            msgdef = store.generate_msgdef(msgtype, ros_version=2)[0]
            rihs01 = store.hash_rihs01(msgtype)
        with self._lock:
            if any(t.name == topic for t in self._topics):
                raise BagError(f'Topic {topic!r} is registered twice')
            self._topics.append(_Topic(topic, msgtype, tuple(qos), msgdef, rihs01))
            self._register(self._topics[-1])
            return len(self._topics)

    def write(self, topic_id: int, log_time: int, data: bytes | memoryview, *,
              publish_time: int | None = None, sequence: int = 0) -> None:
        """Append one serialized message.

        Args:
            topic_id: Id from :meth:`add_topic`.
            log_time: Receive time (ns since the epoch).
            data: CDR bytes, encapsulation header included.
            publish_time: Publisher send time (ns); defaults to ``log_time``.
            sequence: Publisher sequence number (stored modulo 2**32).

        Raises:
            BagError: The bag is closed.
        """
        with self._lock:
            if self._mcap is None:
                raise BagError(f'Bag {self.path} is closed')
            if self._chunk_first_log < 0:
                self._chunk_first_log = log_time
            elif log_time - self._chunk_first_log >= self.chunk_interval_ns:
                self._mcap.flush()
                self._chunk_first_log = log_time
            stats = self._files[-1]
            if self._should_split(stats, log_time):
                self._finish_file()
                self._open_file()
                for topic in self._topics:
                    self._register(topic)
                stats = self._files[-1]
                self._chunk_first_log = log_time
            self._mcap.add_message(topic_id, log_time, bytes(data),
                                   log_time if publish_time is None else publish_time,
                                   sequence & 0xFFFFFFFF)
            self._topics[topic_id - 1].count += 1
            stats.count += 1
            stats.start = min(stats.start, log_time)
            stats.end = max(stats.end, log_time)

    def flush(self) -> None:
        """Close the pending chunk and hand everything to the OS (no fsync)."""
        with self._lock:
            if self._mcap is not None:
                self._mcap.flush()
                self._chunk_first_log = -1

    def flush_if_stale(self, now: int) -> None:
        """Flush when the pending chunk started more than ``chunk_interval_s`` before ``now`` (ns).

        For a periodic timer: it bounds the loss by a kill when messages stop arriving.
        """
        with self._lock:
            if (self._mcap is not None and self._chunk_first_log >= 0
                    and now - self._chunk_first_log >= self.chunk_interval_ns):
                self._mcap.flush()
                self._chunk_first_log = -1

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return {t.name: t.count for t in self._topics}

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._closed

    def close(self) -> dict[str, Any]:
        """Finish the MCAP file (summary, indexes, statistics) and write ``metadata.yaml``.

        Idempotent. Returns the ``rosbag2_bagfile_information`` dict that was written.
        """
        with self._lock:
            if self._closed:
                return self._metadata()
            self._finish_file()
            self._closed = True
            info = self._metadata()
            text = yaml.safe_dump({'rosbag2_bagfile_information': info}, sort_keys=False)
            tmp = self.path / 'metadata.yaml.tmp'
            tmp.write_text(text, encoding='utf-8')
            tmp.replace(self.path / 'metadata.yaml')
            return info

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- internals -------------------------------------------------------------------------

    def _should_split(self, stats: _FileStats, log_time: int) -> bool:
        if not stats.count:
            return False
        if self.split_duration_ns and log_time - stats.start >= self.split_duration_ns:
            return True
        return bool(self.split_size_bytes and self._stream is not None
                    and self._stream.tell() >= self.split_size_bytes)

    def _open_file(self) -> None:
        index = len(self._files)
        path = self.path / f'{self.path.name}_{index}.mcap'
        self._stream = open(path, 'xb')  # noqa: SIM115 (closed in _finish_file)
        self._mcap = McapWriter(self._stream, chunk_size=self.chunk_size,
                                compression=self._compression, index_types=IndexType.ALL,
                                enable_crcs=True, enable_data_crcs=True)
        self._mcap.start(profile='ros2', library='dz_servo')
        # Written first, outside any chunk, so a killed recording still says how it was made.
        self._mcap.add_metadata('ROS_DISTRO', {'ROS_DISTRO': 'jazzy'})
        if self.custom_data:
            self._mcap.add_metadata(DZ_METADATA, dict(self.custom_data))
        self._stream.flush()
        self._files.append(_FileStats(path))
        self._schema_ids: dict[str, int] = {}

    def _register(self, topic: _Topic) -> None:
        assert self._mcap is not None
        schema_id = self._schema_ids.get(topic.msgtype)
        if schema_id is None:
            schema_id = self._mcap.register_schema(topic.msgtype, 'ros2msg',
                                                   topic.msgdef.encode())
            self._schema_ids[topic.msgtype] = schema_id
        self._mcap.register_channel(topic.name, 'cdr', schema_id, {
            'offered_qos_profiles': qos_yaml(topic.qos), 'topic_type_hash': topic.rihs01})

    def _finish_file(self) -> None:
        if self._mcap is None or self._stream is None:
            return
        info = self._metadata()
        self._mcap.add_metadata('rosbag2', {
            'serialized_metadata': yaml.safe_dump(info, sort_keys=False)})
        self._mcap.finish()
        self._stream.close()
        self._mcap = None
        self._stream = None
        self._chunk_first_log = -1

    def _metadata(self) -> dict[str, Any]:
        start = min((f.start for f in self._files if f.count), default=0)
        end = max((f.end for f in self._files if f.count), default=0)
        count = sum(f.count for f in self._files)
        return {
            'version': METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': max(0, end - start)},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': [{
                'topic_metadata': {
                    'name': t.name, 'type': t.msgtype, 'serialization_format': 'cdr',
                    'offered_qos_profiles': dump_qos_v9(list(t.qos)),
                    'type_description_hash': t.rihs01,
                },
                'message_count': t.count,
            } for t in self._topics],
            # Chunk compression lives inside the MCAP file; rosbag2 reports it as none here.
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [f.path.name for f in self._files],
            'files': [{
                'path': f.path.name,
                'starting_time': {'nanoseconds_since_epoch': f.start if f.count else 0},
                'duration': {'nanoseconds': max(0, f.end - f.start) if f.count else 0},
                'message_count': f.count,
            } for f in self._files],
            'custom_data': dict(self.custom_data) or None,
            'ros_distro': 'jazzy',
        }
