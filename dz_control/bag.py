"""Rosbag2 bags with MCAP storage: writing, reading, and recovery of truncated files.

No rclpy import: the recorder node hands serialized CDR bytes to :class:`BagWriter`, the analysis
reads them back with :class:`BagReader`, and both run offline.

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

Layout of a bag directory ``<bag>/``: ``metadata.yaml`` and ``<bag>_0.mcap`` (``_1``, ``_2``...
when split by duration or size).
"""
from __future__ import annotations

import io
import struct
import threading
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Iterator, Mapping, Sequence

import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.data_stream import ReadDataStream
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.typesys import Stores, get_typestore

from dz_control.errors import DzControlError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = [
    'BagError', 'BagMessage', 'BagReader', 'BagReport', 'BagWriter', 'DEFAULT_CHUNK_INTERVAL_S',
    'DEFAULT_CHUNK_SIZE', 'FileReport', 'METADATA_VERSION', 'default_qos', 'header_stamp_ns',
    'recover_bag', 'typestore',
]

METADATA_VERSION = 9
# Uncompressed bytes per chunk; at 2 kHz x 3 JointState topics a run produces ~0.7 MB/s.
DEFAULT_CHUNK_SIZE = 1024 * 1024
# A chunk is also closed when it spans this much log time, so a SIGKILL loses at most this much
# (plus whatever the recorder had not yet taken from DDS).
DEFAULT_CHUNK_INTERVAL_S = 0.5
_MAGIC = b'\x89MCAP0\r\n'
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_METADATA, _OP_DATA_END = 3, 4, 5, 6, 12, 15
_OP_FOOTER = 2
_DZ_METADATA = 'dz_servo'

_TYPESTORE: Typestore | None = None


class BagError(DzControlError):
    """A bag cannot be written or read; the message says which file and why."""


def typestore() -> Typestore:
    """The shared rosbags typestore for ROS 2 Jazzy (message definitions, hashes, CDR codec)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def default_qos(*, reliable: bool = True, depth: int = 100,
                transient_local: bool = False) -> Qos:
    """A rosbags QoS record (what ``metadata.yaml`` calls an offered QoS profile)."""
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, depth,
               QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


def header_stamp_ns(data: bytes | memoryview) -> int:
    """Stamp (ns) of a CDR message whose first field is a Header or a builtin_interfaces/Time.

    Reads the two 32-bit words after the 4-byte encapsulation header without deserializing, so
    the recorder can check stamps in its hot path. ``data[1]`` is 1 for little-endian CDR.
    """
    fmt = '<iI' if data[1] & 1 else '>iI'
    sec, nanosec = struct.unpack_from(fmt, data, 4)
    return sec * 1_000_000_000 + nanosec


def _qos_yaml(qos: Sequence[Qos]) -> str:
    # rosbag2 Jazzy stores the v9 list form, YAML-serialized, in the channel metadata.
    return yaml.safe_dump(dump_qos_v9(list(qos)), default_flow_style=False).strip() if qos else ''


@dataclass
class _Topic:
    name: str
    msgtype: str
    qos: tuple[Qos, ...]
    msgdef: str
    rihs01: str
    count: int = 0


@dataclass
class _FileStats:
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
                                enable_crcs=True)
        self._mcap.start(profile='ros2', library='dz_servo')
        # Written first, outside any chunk, so a killed recording still says how it was made.
        self._mcap.add_metadata('ROS_DISTRO', {'ROS_DISTRO': 'jazzy'})
        if self.custom_data:
            self._mcap.add_metadata(_DZ_METADATA, dict(self.custom_data))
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
            'offered_qos_profiles': _qos_yaml(topic.qos), 'topic_type_hash': topic.rihs01})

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


# -- reading -------------------------------------------------------------------------------


@dataclass(frozen=True)
class BagMessage:
    """One recorded message.

    Attributes:
        topic: Topic name.
        msgtype: ROS 2 type name.
        log_time: Receive time (ns).
        publish_time: Publisher send time (ns).
        sequence: Publisher sequence number (0 when unknown).
        data: CDR bytes.
    """

    topic: str
    msgtype: str
    log_time: int
    publish_time: int
    sequence: int
    data: bytes

    def decode(self) -> Any:
        """Deserialize with the Jazzy typestore (types the bag defines are registered on read)."""
        return typestore().deserialize_cdr(self.data, self.msgtype)


@dataclass
class FileReport:
    """What was found in one MCAP file.

    Attributes:
        path: The file.
        complete: Footer and summary present (the writer closed the file).
        messages: Messages read.
        summary_messages: Message count in the summary statistics (None when missing).
        truncated_bytes: Bytes after the last complete record (0 when complete).
        bad_chunks: Chunks skipped because of a CRC or decompression error.
        last_log_time: Log time of the last message read (ns), 0 when none.
    """

    path: Path
    complete: bool = True
    messages: int = 0
    summary_messages: int | None = None
    truncated_bytes: int = 0
    bad_chunks: int = 0
    last_log_time: int = 0


@dataclass
class BagReport:
    """Integrity report of a bag, filled while its messages are read.

    Attributes:
        path: Bag directory (or single MCAP file).
        has_metadata: ``metadata.yaml`` present and readable.
        version: ``metadata.yaml`` version (0 when missing).
        custom_data: ``custom_data`` of ``metadata.yaml``, else the MCAP ``dz_servo`` record.
        topics: Topic name -> type.
        expected_counts: Per-topic counts from ``metadata.yaml`` (empty when missing).
        counts: Per-topic messages actually read.
        files: Per-file reports.
        read_topics: The topic filter of the last read (None = all); counts are checked
            against the metadata for these only.
    """

    path: Path
    has_metadata: bool = False
    version: int = 0
    custom_data: dict[str, str] = field(default_factory=dict)
    topics: dict[str, str] = field(default_factory=dict)
    expected_counts: dict[str, int] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    files: list[FileReport] = field(default_factory=list)
    read_topics: set[str] | None = None

    def _expected(self) -> dict[str, int]:
        return {k: v for k, v in self.expected_counts.items()
                if self.read_topics is None or k in self.read_topics}

    @property
    def complete(self) -> bool:
        """True when the bag was closed cleanly and every message listed was read."""
        if not self.has_metadata or not all(f.complete and not f.bad_chunks for f in self.files):
            return False
        return all(self.counts.get(k, 0) == v for k, v in self._expected().items())

    @property
    def problems(self) -> list[str]:
        """Human-readable list of what is missing; empty for a complete bag."""
        out: list[str] = []
        if not self.has_metadata:
            out.append('metadata.yaml missing: the recorder did not close the bag (killed?)')
        for f in self.files:
            if not f.complete:
                out.append(f'{f.path.name}: no summary/footer, recovered {f.messages} messages '
                           f'up to the last complete chunk (log time {f.last_log_time} ns); '
                           f'{f.truncated_bytes} trailing bytes lost')
            elif (self.read_topics is None and f.summary_messages is not None
                  and f.summary_messages != f.messages):
                out.append(f'{f.path.name}: summary lists {f.summary_messages} messages, '
                           f'read {f.messages}')
            if f.bad_chunks:
                out.append(f'{f.path.name}: {f.bad_chunks} corrupt chunk(s) skipped')
        for topic, expected in self._expected().items():
            got = self.counts.get(topic, 0)
            if got != expected:
                out.append(f'{topic}: metadata lists {expected} messages, read {got}')
        return out


def _walk_records(stream: io.BufferedReader, size: int,
                  report: FileReport) -> Iterator[Schema | Channel | Message | Metadata]:
    """Records of an MCAP file in order, chunks opened, stopping cleanly at a truncation."""
    if stream.read(8) != _MAGIC:
        raise BagError(f'{report.path}: not an MCAP file (bad magic)')
    pos = 8
    report.complete = False
    while True:
        head = stream.read(9)
        if len(head) < 9:
            break
        opcode, length = struct.unpack('<BQ', head)
        if pos + 9 + length > size:
            break
        body = stream.read(length)
        pos += 9 + length
        if opcode == _OP_FOOTER:
            report.complete = True
            break
        sub = ReadDataStream(io.BytesIO(body))
        try:
            if opcode == _OP_CHUNK:
                # CRC-checked: a chunk torn by a kill or disk error is skipped and counted.
                yield from breakup_chunk(Chunk.read(sub), validate_crc=True)  # type: ignore[misc]
            elif opcode == _OP_SCHEMA:
                yield Schema.read(sub)
            elif opcode == _OP_CHANNEL:
                yield Channel.read(sub)
            elif opcode == _OP_MESSAGE:
                yield Message.read(sub, length)
            elif opcode == _OP_METADATA:
                yield Metadata.read(sub)
        except (McapError, ValueError, zlib.error, struct.error, EOFError) as err:
            del err
            report.bad_chunks += 1
    report.truncated_bytes = 0 if report.complete else size - pos


def _register_schema(schema: Schema) -> None:
    """Add the types of a ros2msg schema to the typestore when the Jazzy store lacks them."""
    store = typestore()
    if schema.name in store.fielddefs or schema.encoding != 'ros2msg':
        return
    from rosbags.typesys import get_types_from_msg

    types: dict[str, Any] = {}
    sections = schema.data.decode().split('=' * 80 + '\n')
    types.update(get_types_from_msg(sections[0], schema.name))
    for section in sections[1:]:
        first, _, body = section.partition('\n')
        name = first.removeprefix('MSG: ').strip()
        if '/msg/' not in name and name.count('/') == 1:
            name = name.replace('/', '/msg/')
        types.update(get_types_from_msg(body, name))
    store.register(types)


class BagReader:
    """Read a bag directory (or a single ``.mcap``) with the ``mcap`` library.

    Intact files are read through their index; a file without summary (writer killed) is
    walked record by record up to its last complete chunk, and :attr:`report` says what was lost.

    Args:
        path: Bag directory or MCAP file.

    Raises:
        BagError: Path missing or holds no MCAP file.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f'Bag {self.path} does not exist')
        self.report = BagReport(self.path)
        meta_path = self.path / 'metadata.yaml'
        files: list[Path] = []
        if self.path.is_dir() and meta_path.exists():
            try:
                info = yaml.safe_load(meta_path.read_text())['rosbag2_bagfile_information']
                self.report.version = int(info['version'])
                files = [self.path / Path(p).name for p in info['relative_file_paths']]
                for entry in info['topics_with_message_count']:
                    meta = entry['topic_metadata']
                    self.report.topics[meta['name']] = meta['type']
                    self.report.expected_counts[meta['name']] = int(entry['message_count'])
                self.report.custom_data = dict(info.get('custom_data') or {})
                self.report.has_metadata = True
            except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as err:
                raise BagError(f'Could not read metadata at {meta_path}: {err}') from None
        if not files:
            files = (sorted(self.path.glob('*.mcap'), key=_file_index) if self.path.is_dir()
                     else [self.path])
        if not files:
            raise BagError(f'No MCAP file in {self.path}')
        self._files = files

    def messages(self, topics: Sequence[str] | None = None) -> Iterator[BagMessage]:
        """Messages in log-time order per file, files in order; fills :attr:`report`.

        Args:
            topics: Only these topics (all when None).
        """
        self.report.files = []
        self.report.counts = {}
        wanted = set(topics) if topics is not None else None
        self.report.read_topics = wanted
        for path in self._files:
            rep = FileReport(path)
            self.report.files.append(rep)
            if not path.exists():
                rep.complete = False
                continue
            yield from self._read_file(path, rep, wanted)

    def read_all(self, topics: Sequence[str] | None = None) -> list[BagMessage]:
        """All messages as a list (see :meth:`messages`)."""
        return list(self.messages(topics))

    def _read_file(self, path: Path, rep: FileReport,
                   wanted: set[str] | None) -> Iterator[BagMessage]:
        size = path.stat().st_size
        with path.open('rb') as stream:
            summary = None
            try:
                summary = make_reader(stream).get_summary()
            except (McapError, ValueError, struct.error, EOFError):
                summary = None
            if summary is not None and summary.statistics is not None:
                rep.summary_messages = summary.statistics.message_count
                for schema in summary.schemas.values():
                    _register_schema(schema)
                stream.seek(0)
                reader = make_reader(stream)
                if not self.report.custom_data:
                    for meta in reader.iter_metadata():
                        if meta.name == _DZ_METADATA:
                            self.report.custom_data = dict(meta.metadata)
                stream.seek(0)
                for schema, channel, msg in make_reader(stream).iter_messages(
                        topics=list(wanted) if wanted is not None else None):
                    assert schema is not None
                    self.report.topics.setdefault(channel.topic, schema.name)
                    yield self._count(rep, BagMessage(channel.topic, schema.name, msg.log_time,
                                                      msg.publish_time, msg.sequence, msg.data))
                return
            stream.seek(0)
            schemas: dict[int, Schema] = {}
            channels: dict[int, Channel] = {}
            for rec in _walk_records(stream, size, rep):
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                    _register_schema(rec)
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Metadata):
                    if rec.name == _DZ_METADATA and not self.report.custom_data:
                        self.report.custom_data = dict(rec.metadata)
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    channel = channels[rec.channel_id]
                    if wanted is not None and channel.topic not in wanted:
                        continue
                    msgtype = schemas[channel.schema_id].name
                    self.report.topics.setdefault(channel.topic, msgtype)
                    yield self._count(rep, BagMessage(channel.topic, msgtype, rec.log_time,
                                                      rec.publish_time, rec.sequence, rec.data))

    def _count(self, rep: FileReport, msg: BagMessage) -> BagMessage:
        rep.messages += 1
        rep.last_log_time = max(rep.last_log_time, msg.log_time)
        self.report.counts[msg.topic] = self.report.counts.get(msg.topic, 0) + 1
        return msg


def _file_index(path: Path) -> tuple[int, str]:
    stem = path.stem.rpartition('_')[2]
    return (int(stem), path.name) if stem.isdigit() else (0, path.name)


def recover_bag(src: str | Path, dst: str | Path) -> BagReport:
    """Rewrite what is readable of ``src`` into a closed bag ``dst``, with a loss note.

    ``dst/metadata.yaml`` gets ``custom_data['dz_servo.recovery']`` listing the problems, so
    ``ros2 bag info``, Foxglove and our analysis can open it and still see what was lost.

    Returns:
        The report of reading ``src``.
    """
    reader = BagReader(src)
    messages = reader.read_all()
    report = reader.report
    qos: dict[str, list[Qos]] = {}
    for path in reader._files:  # noqa: SLF001 (same module)
        if not path.exists():
            continue
        with path.open('rb') as stream:
            for rec in _walk_records(stream, path.stat().st_size, FileReport(path)):
                if isinstance(rec, Channel) and rec.topic not in qos:
                    qos[rec.topic] = parse_qos(rec.metadata.get('offered_qos_profiles', ''))
    with BagWriter(dst, custom_data=report.custom_data) as out:
        ids = {topic: out.add_topic(topic, msgtype, qos=qos.get(topic, ()))
               for topic, msgtype in report.topics.items()}
        for msg in messages:
            out.write(ids[msg.topic], msg.log_time, msg.data, publish_time=msg.publish_time,
                      sequence=msg.sequence)
        out.set_custom_data('dz_servo.recovery',
                            '\n'.join(report.problems) or 'source bag was complete')
    return report
